"""fleet_keys: a fleet's key store: create it, rotate keys, list fingerprints, put signing keys on the autopilots.

    fleet_keys init FLEET.yaml [--store DIR] [--force]
    fleet_keys show FLEET.yaml [--store DIR]
    fleet_keys rotate FLEET.yaml {fleet,mavlink,command} [--retire] [--store DIR]
    fleet_keys install-signing FLEET.yaml --boat BOAT --connection /dev/ttyACM0,115200 [--store DIR]

The store (``core.auth.KeyStore``; default: ``<fleet file stem>.keys/`` next to the fleet file) holds one MAVLink 2
signing key per boat, the fleet HMAC key of the inter-boat visits envelope and the shore's command key pair. No
key is ever printed, logged or put in an error message: ``show`` lists ids and fingerprints. ``install-signing``
sends the boat's key with SETUP_SIGNING over a link you trust (USB or serial at the dock, never the radio) and
waits for the autopilot's first heartbeat signed with it; after a ``rotate mavlink`` it signs that request with
the boat's previous key. docs/SECURITY.md says which key goes where.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

PROG = "fleet_keys"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Create and manage a fleet's keys (MAVLink signing, "
                                "inter-boat message authentication, shore commands); keys are never printed.")
    sub = p.add_subparsers(dest="verb", required=True)

    def verb(name: str, help_: str) -> argparse.ArgumentParser:
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.add_argument("fleet", help="fleet YAML file (its boats get keys)")
        sp.add_argument("--store", metavar="DIR", help="key store folder (default: <fleet stem>.keys next to it)")
        return sp

    init = verb("init", "create the key store: a MAVLink key per boat, the fleet key, the shore command key")
    init.add_argument("--force", action="store_true", help="replace an existing store's keys (autopilots then "
                      "need install-signing again)")
    verb("show", "list the keys: role, id or boat, fingerprint, file mode (never the keys)")
    rot = verb("rotate", "make new keys of one kind; old fleet/command ids stay valid until --retire")
    rot.add_argument("what", choices=("fleet", "mavlink", "command"))
    rot.add_argument("--retire", action="store_true", help="fleet/command: delete every older key id")
    inst = verb("install-signing", "put a boat's MAVLink signing key on its autopilot (SETUP_SIGNING) over a "
                "trusted link and confirm it")
    inst.add_argument("--boat", required=True, help="boat name or index in the fleet file")
    inst.add_argument("--connection", required=True, help="the trusted link: /dev/ttyACM0,115200 (USB), "
                      "tcp:HOST:PORT (SITL)")
    inst.add_argument("--timeout", type=float, default=15.0, help="seconds to wait for the signed heartbeat")
    return p


def store_path(fleet: str, store: str | None) -> Path:
    """``--store`` or ``<fleet stem>.keys`` next to the fleet file (the path fleet_mission's bridges read)."""
    from ..fleet.model import key_store_path

    return key_store_path(fleet, store)


def fleet_boats(fleet: str) -> list[str]:
    """The boat names of a fleet file (fleet.config validates it)."""
    from ..fleet.config import load_fleet

    return [b.name for b in load_fleet(fleet).boats]


def _boat(boats: list[str], given: str) -> str:
    if given in boats:
        return given
    if given.isdigit() and int(given) < len(boats):
        return boats[int(given)]
    raise ValueError(f"--boat {given!r} is not a boat of the fleet ({', '.join(boats)})")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ..core.auth import AuthError, KeyStore, KeyStoreError
    from ..fleet.config import FleetConfigError
    from ..mavlink.errors import MavlinkError

    store = KeyStore(store_path(args.fleet, args.store))
    try:
        boats = fleet_boats(args.fleet)
        if args.verb == "init":
            store.init(boats, force=args.force)
            print(f"{PROG}: key store {store.root}: {len(boats)} MAVLink keys, fleet key 0, shore command key 0")
            print(f"{PROG}: next: fleet_keys install-signing {args.fleet} --boat BOAT --connection DEVICE,BAUD "
                  "for each boat, over USB at the dock")
        elif args.verb == "show":
            _show(store)
        elif args.verb == "rotate":
            for line in store.rotate(args.what, boats, retire=args.retire):
                print(f"{PROG}: {line}")
        else:
            return _install(store, boats, args)
    except (KeyStoreError, AuthError, FleetConfigError, ValueError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except MavlinkError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    return 0


def _show(store) -> None:
    from ..core.auth import KeyStoreError

    if not store.exists():
        raise KeyStoreError(f"{store.root}: no key store (run fleet_keys init)")
    current = store.current_fleet_key()[0]
    print(f"key store {store.root}")
    for k in store.listing():
        note = " (current)" if k.role == "fleet" and k.name == str(current) else ""
        print(f"  {k.role:<15} {k.name:<10} {k.fingerprint}  mode {k.mode:04o}{note}")
    for p in store.too_open():
        print(f"  WARNING: {p} is accessible to group/others or a symlink: chmod go-rwx", file=sys.stderr)


def _install(store, boats: list[str], args: argparse.Namespace) -> int:
    from ..mavlink.signing_setup import install_signing

    boat = _boat(boats, args.boat)
    key = store.mavlink_key(boat)
    got = install_signing(args.connection, key, current_key=store.retired_mavlink_key(boat), timeout=args.timeout)
    print(f"{PROG}: {boat}: system {got.target_system} signs with key {got.fingerprint} "
          f"(confirmed after {got.confirmed_after_s:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
