"""Network defaults: ``imu-lsl`` keeps LSL on this machine, ``leap-ws`` refuses other hosts.

LSL runs against a real pylsl outlet in another process; each source runs in a fresh
process too, since liblsl reads its configuration once per process.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest
from teleop_imu.lsl import LOCAL_CONFIG, keep_lsl_local
from teleop_leap.sources import LeapWsSource, url_problem

from console import DeviceError, PluginContext

ROOT = Path(__file__).resolve().parents[1]
OUTLET = """
import sys, time, uuid
import pylsl
info = pylsl.StreamInfo(sys.argv[1], "MoCap", 21, 100.0, "float32", uuid.uuid4().hex)
outlet = pylsl.StreamOutlet(info)
row = [1.0, 0.0, 0.0, 0.0, 0.1, -0.2, 0.3] * 3
print("ready", flush=True)
t_end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < t_end:
    outlet.push_sample(row)
    time.sleep(0.01)
"""
SOURCE = """
import json, os, stat, sys, time
from teleop_imu.lsl import ImuLslSource
from console import check_sample
src = ImuLslSource({"stream": sys.argv[1], "marker_stream": "", "layout": "teleop"})
src.open()
samples, t_end = [], time.monotonic() + 15.0
while time.monotonic() < t_end and len(samples) < 20:
    s = src.read(time.monotonic_ns())
    if s is not None:
        samples.append(s)
    time.sleep(0.005)
src.close()
cfg = os.environ.get("LSLAPICFG", "")
problems = [check_sample(s, ImuLslSource.bounds, p) for p, s in zip([None] + samples, samples)]
print(json.dumps({
    "cfg": cfg, "text": open(cfg).read() if cfg else "",
    "dir_mode": stat.S_IMODE(os.stat(os.path.dirname(cfg)).st_mode) if cfg else 0,
    "file_mode": stat.S_IMODE(os.stat(cfg).st_mode) if cfg else 0,
    "samples": len(samples), "valid": all(s.valid for s in samples),
    "problems": [p for p in problems if p]}))
"""


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "plugins")])
    env.update(extra)
    return env


def _run_source_beside_an_outlet(env: dict[str, str]) -> tuple[dict, str]:
    name = f"imu-{uuid.uuid4().hex[:8]}"
    outlet = subprocess.Popen([sys.executable, "-c", OUTLET, name, "30"], env=_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert outlet.stdout.readline().strip() == "ready"
        run = subprocess.run([sys.executable, "-c", SOURCE, name], env=env,
                             capture_output=True, text=True, timeout=60)
    finally:
        outlet.kill()
        outlet.wait()
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1]), run.stderr


def test_imu_lsl_writes_a_machine_only_lsl_config_and_still_reads_a_local_outlet():
    out, stderr = _run_source_beside_an_outlet(_env())
    assert out["samples"] == 20 and out["valid"] and out["problems"] == [], out
    cfg = Path(out["cfg"])
    assert cfg.name == "lsl_api.cfg" and out["text"] == LOCAL_CONFIG
    assert "AddressesOverride = {224.0.0.183}" in out["text"] and "TTLOverride = 0" in out["text"]
    assert out["dir_mode"] == 0o700 and out["file_mode"] == 0o600
    assert f"Configuration loaded from {cfg}" in stderr  # liblsl's own log: it took our file
    assert not cfg.parent.exists()  # removed when the process exited


def test_a_user_lsl_config_wins(tmp_path: Path):
    mine = tmp_path / "mine.cfg"
    mine.write_text("[multicast]\nResolveScope = machine\n")
    out, stderr = _run_source_beside_an_outlet(_env(LSLAPICFG=str(mine)))
    assert out["cfg"] == str(mine) and out["text"] == mine.read_text()
    assert out["samples"] == 20 and out["valid"]
    assert f"Configuration loaded from {mine}" in stderr


def test_keep_lsl_local_leaves_a_user_setting_alone(monkeypatch, tmp_path: Path):
    monkeypatch.setenv("LSLAPICFG", str(tmp_path / "theirs.cfg"))
    assert keep_lsl_local() is None
    assert os.environ["LSLAPICFG"] == str(tmp_path / "theirs.cfg")


def test_imu_lsl_refuses_to_open_when_it_cannot_keep_lsl_local(monkeypatch, tmp_path: Path):
    import tempfile

    from teleop_imu import lsl

    not_a_dir = tmp_path / "tmp-is-a-file"
    not_a_dir.write_text("")
    monkeypatch.delenv("LSLAPICFG", raising=False)
    monkeypatch.setattr(lsl, "_written", None)
    monkeypatch.setattr(tempfile, "tempdir", str(not_a_dir))
    src = lsl.ImuLslSource({"stream": "nowhere", "marker_stream": ""})
    with pytest.raises(DeviceError, match=f"imu-lsl: cannot write the machine-only LSL "
                                          f"configuration in {not_a_dir}: .*set LSLAPICFG"):
        src.open()
    assert src._thread is None and "LSLAPICFG" not in os.environ


# ------------------------------------------------------------------ leap-ws hosts

def test_url_problem_accepts_this_machine_only():
    for url in ("ws://127.0.0.1:6437", "ws://localhost:6437/v6.json", "ws://[::1]:6437",
                "wss://127.8.9.10:1"):
        assert url_problem(url, False) == "", url
    for url in ("ws://192.0.2.7:6437", "ws://leap.example.org:6437", "ws://0.0.0.0:6437",
                "ws://[2001:db8::1]:6437"):
        assert "needs allow_remote = true" in url_problem(url, False), url
        assert url_problem(url, True) == "", url
    assert "must start with ws://" in url_problem("http://127.0.0.1:6437", True)
    assert "names no host" in url_problem("ws://:6437", True)


def _this_machines_address() -> str | None:
    """A non-loopback IPv4 address of this machine (no packet is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))
        except OSError:
            return None
        addr = s.getsockname()[0]
    return None if addr.startswith("127.") else addr


class Listener:
    """A TCP listener on every interface that counts the connections it accepts."""

    def __init__(self) -> None:
        self.sock = socket.create_server(("0.0.0.0", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.accepted = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except (TimeoutError, OSError):
                continue
            self.accepted += 1
            conn.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def test_leap_ws_refuses_another_host_before_connecting_unless_allowed():
    addr = _this_machines_address()
    if addr is None:
        pytest.skip("this machine has no non-loopback IPv4 address")
    listener = Listener()
    url = f"ws://{addr}:{listener.port}"
    try:
        src = LeapWsSource({"url": url}, PluginContext(role="hand"))
        with pytest.raises(DeviceError, match=f"host '{addr}' is not this machine"):
            src.open()
        time.sleep(0.3)
        assert listener.accepted == 0 and getattr(src, "_thread", None) is None
        allowed = LeapWsSource({"url": url, "allow_remote": True, "reconnect_s": 0.05},
                               PluginContext(role="hand"))
        allowed.open()
        try:
            t_end = time.monotonic() + 5.0
            while listener.accepted == 0 and time.monotonic() < t_end:
                time.sleep(0.02)
            assert listener.accepted >= 1  # allowed: it does connect to that host
        finally:
            allowed.close()
    finally:
        listener.close()


def test_profile_check_names_the_url_and_allow_remote(tmp_path: Path):
    text = (ROOT / "profiles" / "hybrid.toml").read_text()
    assert 'url = "ws://127.0.0.1:6437/v6.json"' in text
    remote = tmp_path / "remote.toml"
    remote.write_text(text.replace("ws://127.0.0.1:6437", "ws://192.0.2.7:6437"))
    allowed = tmp_path / "allowed.toml"
    allowed.write_text(text.replace('url = "ws://127.0.0.1:6437/v6.json"',
                                    'url = "ws://192.0.2.7:6437/v6.json"\nallow_remote = true'))

    def check(path: Path) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "console.cli", "profile", "check",
                               str(path)], env=_env(), capture_output=True, text=True,
                              timeout=60)

    run = check(remote)
    assert run.returncode == 2, run
    line = next(x for x in run.stderr.splitlines() + run.stdout.splitlines() if "url" in x)
    lineno = text.splitlines().index('url = "ws://127.0.0.1:6437/v6.json"') + 1
    assert line == (f"{remote}:{lineno}: input.hand.url: 'ws://192.0.2.7:6437/v6.json': host "
                    "'192.0.2.7' is not this machine (loopback); hand tracking from another "
                    "host needs allow_remote = true"), line
    ok = check(allowed)
    assert ok.returncode == 0, ok.stderr + ok.stdout


def test_hybrid_profile_still_checks():
    run = subprocess.run([sys.executable, "-m", "console.cli", "profile", "check",
                          str(ROOT / "profiles" / "hybrid.toml")], env=_env(),
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
