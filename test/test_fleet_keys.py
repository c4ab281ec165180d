"""fleet_keys CLI and core.auth.KeyStore: private files, no key ever printed, refusals, rotation, install-signing."""

from __future__ import annotations

import shutil
import stat

import pytest

from asv_sampling.cli.fleet_keys import main
from asv_sampling.core.auth import KeyStore, Receiver, key_fingerprint, seal
from asv_sampling.mavlink.link import load_signing_key
from asv_sampling.paths import share_path


@pytest.fixture
def fleet(tmp_path):
    path = tmp_path / "bay" / "fleet.yaml"
    path.parent.mkdir()
    shutil.copy(share_path("config", "fleet_default.yaml"), path)
    return path


def all_key_hex(store: KeyStore) -> list[str]:
    return [p.read_text().strip() for p in store.root.rglob("*.key")] + \
           [p.read_text().strip() for p in store.root.rglob("*.pub")]


def run(capsys, *argv) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out + out.err


def test_init_writes_private_files_next_to_the_fleet_and_prints_no_key(fleet, capsys):
    code, text = run(capsys, "init", fleet)
    assert code == 0
    store = KeyStore(fleet.with_name("fleet.keys"))
    assert stat.S_IMODE(store.root.stat().st_mode) == 0o700
    files = [p for p in store.root.rglob("*") if p.is_file()]
    assert sorted(p.relative_to(store.root).as_posix() for p in files) == [
        "command/0.key", "command/0.pub", "fleet/0.key", "mavlink/boat0.key", "mavlink/boat1.key",
        "mavlink/boat2.key"]
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in files)
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o700 for p in store.root.rglob("*") if p.is_dir())
    keys = all_key_hex(store)
    assert len(set(keys)) == len(keys) == 6
    assert not any(k in text for k in keys)
    # what the nodes read: the bridge's signing key loader, the visits receiver
    assert load_signing_key(store.mavlink_key_path("boat1")) == store.mavlink_key("boat1")
    kid, key = store.current_fleet_key()
    assert Receiver(store.fleet_keys(), range(3)).accept(seal(b"x", key=key, key_id=kid, sender=2, counter=1)).ok

    code, text = run(capsys, "show", fleet)
    assert code == 0 and not any(k in text for k in keys) and "WARNING" not in text
    assert key_fingerprint(store.mavlink_key("boat2")) in text and "(current)" in text


def test_init_refuses_to_overwrite_and_force_replaces(fleet, capsys):
    assert run(capsys, "init", fleet)[0] == 0
    store = KeyStore(fleet.with_name("fleet.keys"))
    before = store.mavlink_key("boat0")
    code, text = run(capsys, "init", fleet)
    assert code == 2 and "already here" in text and "--force" in text
    assert store.mavlink_key("boat0") == before
    assert run(capsys, "init", fleet, "--force")[0] == 0
    assert store.mavlink_key("boat0") != before
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in store.root.rglob("*.key"))


def test_rotation_keeps_old_ids_until_retired_and_keeps_the_old_mavlink_key(fleet, tmp_path, capsys):
    store_dir = tmp_path / "elsewhere"
    assert run(capsys, "init", fleet, "--store", store_dir)[0] == 0
    store = KeyStore(store_dir)
    old_fleet = store.fleet_keys()[0]
    old_boat = store.mavlink_key("boat1")
    code, text = run(capsys, "rotate", fleet, "fleet", "--store", store_dir)
    assert code == 0 and "fleet key 1" in text
    assert sorted(store.fleet_keys()) == [0, 1] and store.fleet_keys()[0] == old_fleet
    assert store.current_fleet_key()[0] == 1
    run(capsys, "rotate", fleet, "fleet", "--retire", "--store", store_dir)
    assert sorted(store.fleet_keys()) == [2]
    run(capsys, "rotate", fleet, "mavlink", "--store", store_dir)
    assert store.retired_mavlink_key("boat1") == old_boat and store.mavlink_key("boat1") != old_boat
    code, text = run(capsys, "rotate", fleet, "command", "--store", store_dir)
    assert code == 0 and sorted(store.command_public_keys()) == [0, 1]
    assert not any(k in text for k in all_key_hex(store) + [old_boat.hex(), old_fleet.hex()])


def test_show_warns_about_an_open_store_and_bad_input_is_one_line(fleet, capsys):
    code, text = run(capsys, "show", fleet)
    assert code == 2 and "no key store" in text
    run(capsys, "init", fleet)
    store = KeyStore(fleet.with_name("fleet.keys"))
    store.mavlink_key_path("boat0").chmod(0o644)
    assert "WARNING" in run(capsys, "show", fleet)[1]
    secret = store.root / "fleet" / "0.key"
    secret.write_text("not hex at all but secret-ish\n")
    code, text = run(capsys, "show", fleet)
    assert code == 2 and "not a key file" in text and "secret-ish" not in text
    code, text = run(capsys, "install-signing", fleet, "--boat", "boat9", "--connection", "tcp:127.0.0.1:1")
    assert code == 2 and "boat9" in text and len(text.strip().splitlines()) == 1


@pytest.mark.timeout(60)
def test_install_signing_puts_the_boats_key_on_the_autopilot(fleet, capsys):
    from test_signing_setup import AutopilotEnd

    run(capsys, "init", fleet)
    store = KeyStore(fleet.with_name("fleet.keys"))
    end = AutopilotEnd()
    end.start()
    try:
        code, text = run(capsys, "install-signing", fleet, "--boat", "1", "--connection",
                         f"tcp:127.0.0.1:{end.port}", "--timeout", "20")
    finally:
        end.stop.set()
        end.join(timeout=5)
    assert code == 0 and end.key == store.mavlink_key("boat1")
    assert key_fingerprint(end.key) in text and end.key.hex() not in text
