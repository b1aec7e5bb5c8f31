"""Every ``orbit`` entry point against a table of bad inputs: each is refused before anything flies,
with exit status 2 and exactly one line on stderr that names the field or flag.

The real console script runs each case (``python -m companion.cli``, what ``orbit`` calls). Files
the cases need are written into a per-test folder; ``{d}`` in an argument is that folder.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sitl.ports import free_udp_port

ROOT = Path(__file__).resolve().parents[1]
SWARM = str(ROOT / "configs" / "swarms" / "sitl_fast3.yaml")
VEHICLE = str(ROOT / "configs" / "vehicles" / "example_uav1.yaml")
SCENARIO = str(ROOT / "configs" / "scenarios" / "paper_10uav.yaml")


def _scenario(**changes) -> str:
    data = yaml.safe_load(Path(SCENARIO).read_text())
    for path, value in changes.items():
        node = data
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node.setdefault(k, {})
        last = keys[-1]
        if last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value
    return yaml.safe_dump(data)


def _swarm_text(**top) -> str:
    data = yaml.safe_load(Path(SWARM).read_text())
    data.update(top)
    return yaml.safe_dump(data)


_same_start = yaml.safe_load(Path(SCENARIO).read_text())
_same_start["uavs"][1] = dict(_same_start["uavs"][0], id=_same_start["uavs"][1]["id"])
_swarm = yaml.safe_load(Path(SWARM).read_text())
_swarm_bad_uri = dict(_swarm, vehicles=[dict(v) for v in _swarm["vehicles"]])
_swarm_bad_uri["vehicles"][1]["autopilot"] = "udpout:nowhere"
_swarm_bad_peer = dict(_swarm, peers=dict(_swarm["peers"], uri="relay:no-such-host.invalid:14600"))

#: files a case may name: {d}/NAME
FILES: dict[str, str | bytes] = {
    "file": "just a file\n",
    "latin1.yaml": "name: caf\xe9\n".encode("latin-1"),
    "list.yaml": "- 1\n- 2\n",
    "dupkey.yaml": Path(SCENARIO).read_text() + "\nname: again\n",
    "seed_abc.yaml": _scenario(wind={"seed": "abc"}),
    "seed_nan.yaml": _scenario(wind={"seed": float("nan")}),
    "x_text.yaml": _scenario(uavs__0__x_m="3e3"),
    "radius_huge.yaml": _scenario(circle={"center_m": [0.0, 0.0], "radius_m": 1e300}),
    "same_start.yaml": yaml.safe_dump(_same_start),
    "r_uav_huge.yaml": _scenario(airframe=dict(yaml.safe_load(Path(SCENARIO).read_text())["airframe"], r_uav_m=1e300)),
    "dt_tiny.yaml": _scenario(sim={"dt_s": 1e-12, "t_max_s": 4000.0}),
    "swarm_bad_uri.yaml": yaml.safe_dump(_swarm_bad_uri),
    "swarm_bad_peer.yaml": yaml.safe_dump(_swarm_bad_peer),
    "mission_huge.yaml": _swarm_text(mission=dict(_swarm["mission"], radius_m=1e300)),
    "log/inputs.jsonl": b"\x89PNG\r\n\x1a\n\x00\xff\xfe binary\n",
    "badjson/inputs.jsonl": "{not json\n{still not\n",
    "typed/inputs.jsonl": '{"engage": 0.0, "uav_id": "one", "params": {}}\n',
    "typed2/inputs.jsonl": '{"engage": 0.0, "uav_id": 1, "params": {"airframe": 3}}\n',
}

# (id, argv, the word stderr must name)
CASES = [
    # ---- the top level
    ("no-command", [], "COMMAND"),
    ("unknown-command", ["fly"], "COMMAND"),
    # ---- simulate
    ("sim-sample-nan", ["simulate", "--sample-s", "nan"], "--sample-s"),
    ("sim-sample-neg", ["simulate", "--sample-s", "-1"], "--sample-s"),
    ("sim-sample-zero", ["simulate", "--sample-s", "0"], "--sample-s"),
    ("sim-sample-huge", ["simulate", "--sample-s", "1e9"], "--sample-s"),
    ("sim-out-is-file", ["simulate", "--out", "{d}/file"], "--out"),
    ("sim-out-under-file", ["simulate", "--out", "{d}/file/sub"], "--out"),
    ("sim-no-such-scenario", ["simulate", "{d}/nope.yaml"], "nope.yaml"),
    ("sim-scenario-is-dir", ["simulate", "{d}"], "folder"),
    ("sim-not-utf8", ["simulate", "{d}/latin1.yaml"], "UTF-8"),
    ("sim-top-level-list", ["simulate", "{d}/list.yaml"], "mapping"),
    ("sim-duplicate-key", ["simulate", "{d}/dupkey.yaml"], "twice"),
    ("sim-seed-abc", ["simulate", "{d}/seed_abc.yaml"], "wind.seed"),
    ("sim-seed-nan", ["simulate", "{d}/seed_nan.yaml"], "wind.seed"),
    ("sim-x-as-text", ["simulate", "{d}/x_text.yaml"], "uavs[0].x_m"),
    ("sim-radius-huge", ["simulate", "{d}/radius_huge.yaml"], "circle.radius_m"),
    ("sim-assumption1", ["simulate", "{d}/same_start.yaml"], "Assumption-1"),
    ("sim-r-uav-huge", ["simulate", "{d}/r_uav_huge.yaml"], "airframe.r_uav_m"),
    ("sim-dt-tiny", ["simulate", "{d}/dt_tiny.yaml"], "sim.dt_s"),
    # ---- demo (all refused before the SITL or any companion starts)
    ("demo-t-max-neg", ["demo", "--t-max-s", "-5"], "--t-max-s"),
    ("demo-t-max-zero", ["demo", "--t-max-s", "0"], "--t-max-s"),
    ("demo-speedup-neg", ["demo", "--speedup", "-1"], "--speedup"),
    ("demo-speedup-nan", ["demo", "--speedup", "nan"], "--speedup"),
    ("demo-scale-zero", ["demo", "--scale", "0"], "--scale"),
    ("demo-out-is-file", ["demo", "--out", "{d}/file"], "--out"),
    ("demo-assumption1", ["demo", "{d}/same_start.yaml"], "Assumption-1"),
    ("demo-too-fast", ["demo", "{d}/many.yaml", "--speedup", "100"], "--speedup"),
    ("demo-too-many", ["demo", "{d}/toomany.yaml"], "uavs"),
    # ---- sitl
    ("sitl-physics-zero", ["sitl", "--physics-hz", "0"], "--physics-hz"),
    ("sitl-physics-nan", ["sitl", "--physics-hz", "nan"], "--physics-hz"),
    ("sitl-physics-neg", ["sitl", "--physics-hz", "-5"], "--physics-hz"),
    ("sitl-speedup-inf", ["sitl", "--speedup", "inf"], "--speedup"),
    ("sitl-port-big", ["sitl", "--base-port", "70000"], "--base-port"),
    ("sitl-turbulence", ["sitl", "--turbulence", "9"], "--turbulence"),
    ("sitl-push", ["sitl", "--push", "nohostport"], "--push"),
    ("sitl-out-dir-file", ["sitl", "--out-dir", "{d}/file", "--duration-s", "1"], "--out-dir"),
    ("sitl-assumption1", ["sitl", "{d}/same_start.yaml", "--duration-s", "1"], "Assumption-1"),
    # ---- companion
    ("comp-timeout-nan", ["companion", "--config", SWARM, "--id", "1", "--connect-timeout-s", "nan"],
     "--connect-timeout-s"),
    ("comp-timeout-zero", ["companion", "--config", SWARM, "--id", "1", "--connect-timeout-s", "0"],
     "--connect-timeout-s"),
    ("comp-timeout-neg", ["companion", "--config", SWARM, "--id", "1", "--connect-timeout-s", "-1"],
     "--connect-timeout-s"),
    ("comp-no-id", ["companion", "--config", SWARM], "--id"),
    ("comp-id-not-in-swarm", ["companion", "--config", SWARM, "--id", "9"], "--id"),
    ("comp-serial-missing", ["companion", "--config", SWARM, "--id", "1", "--autopilot", "{d}/ttyNONE,921600",
                             "--log-dir", "{d}/logs"], "--autopilot"),
    ("comp-serial-not-tty", ["companion", "--config", SWARM, "--id", "1", "--autopilot", "/dev/ttyAMA9,921600",
                             "--log-dir", "{d}/logs"], "--autopilot"),
    ("comp-tcp-refused", ["companion", "--config", SWARM, "--id", "1", "--autopilot", "tcp:127.0.0.1:{free}",
                          "--log-dir", "{d}/logs"], "--autopilot"),
    ("comp-udpin-not-here", ["companion", "--config", SWARM, "--id", "1", "--autopilot", "udpin:192.0.2.1:14550",
                             "--log-dir", "{d}/logs"], "--autopilot"),
    ("comp-udpout-no-host", ["companion", "--config", SWARM, "--id", "1", "--autopilot",
                             "udpout:no-such-host.invalid:5760", "--log-dir", "{d}/logs"], "--autopilot"),
    ("comp-bad-uri", ["companion", "--config", SWARM, "--id", "1", "--autopilot", "serial:fast"], "--autopilot"),
    ("comp-log-dir-file", ["companion", "--config", SWARM, "--id", "1", "--log-dir", "{d}/file"], "--log-dir"),
    ("comp-peer-host", ["companion", "--config", "{d}/swarm_bad_peer.yaml", "--id", "1", "--autopilot",
                        "udpout:127.0.0.1:{free}", "--log-dir", "{d}/logs"], "peers.uri"),
    ("comp-swarm-vehicle-uri", ["companion", "--config", "{d}/swarm_bad_uri.yaml", "--id", "2"],
     "vehicles[1].autopilot"),
    ("comp-mission-huge", ["companion", "--config", "{d}/mission_huge.yaml", "--id", "1"], "mission.radius_m"),
    ("comp-config-not-utf8", ["companion", "--config", "{d}/latin1.yaml", "--id", "1"], "UTF-8"),
    # ---- radio
    ("radio-port-big", ["radio", "--port", "99999"], "--port"),
    ("radio-port-neg", ["radio", "--port", "-1"], "--port"),
    ("radio-duration-neg", ["radio", "--duration-s", "-1"], "--duration-s"),
    ("radio-duration-nan", ["radio", "--duration-s", "nan"], "--duration-s"),
    ("radio-latency-neg", ["radio", "--latency-ms", "-5"], "--latency-ms"),
    ("radio-loss-big", ["radio", "--loss", "1.5"], "--loss"),
    ("radio-host-not-here", ["radio", "--host", "192.0.2.1", "--port", "0", "--duration-s", "1"], "--host"),
    # ---- preflight
    ("pre-wind-neg", ["preflight", "--config", VEHICLE, "--wind-mps", "-5"], "--wind-mps"),
    ("pre-timeout-nan", ["preflight", "--config", VEHICLE, "--timeout-s", "nan"], "--timeout-s"),
    ("pre-swarm-as-config", ["preflight", "--config", SWARM], "--swarm"),
    ("pre-none", ["preflight"], "--swarm"),
    # ---- envelope
    ("env-wind-neg", ["envelope", SCENARIO, "--wind-mps", "-5"], "--wind-mps"),
    ("env-roll-90", ["envelope", SCENARIO, "--roll-limit-deg", "90"], "--roll-limit-deg"),
    ("env-no-file", ["envelope", "{d}/nope.yaml"], "nope.yaml"),
    ("env-dir", ["envelope", "{d}"], "folder"),
    # ---- analyze
    ("an-sample-zero", ["analyze", "{d}/log", "--sample-s", "0"], "--sample-s"),
    ("an-sample-nan", ["analyze", "{d}/log", "--sample-s", "nan"], "--sample-s"),
    ("an-binary", ["analyze", "{d}/log"], "UTF-8"),
    ("an-bad-json", ["analyze", "{d}/badjson"], "not JSON"),
    ("an-typed", ["analyze", "{d}/typed"], "inputs.jsonl"),
    ("an-no-logs", ["analyze", "{d}/nothing"], "nothing"),
    ("an-ulog-not-id-path", ["analyze", "{d}/log", "--ulog", "flight.ulg"], "--ulog"),
    ("an-ulog-missing", ["analyze", "{d}/log", "--ulog", "1={d}/none.ulg"], "--ulog"),
    # ---- replay
    ("rep-binary", ["replay", "{d}/log"], "UTF-8"),
    ("rep-bad-json", ["replay", "{d}/badjson"], "not JSON"),
    ("rep-typed", ["replay", "{d}/typed"], "inputs.jsonl"),
    ("rep-typed-params", ["replay", "{d}/typed2"], "inputs.jsonl"),
    ("rep-show-neg", ["replay", "{d}/log", "--show", "-1"], "--show"),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bad")
    files = dict(FILES)
    # a swarm as large as the demo flies on this machine, and one more UAV (machine-independent cases)
    from sitl.demo import DEMO_UAVS_PER_CORE
    from companion.scenario import dump_scenario_dict, load_scenario
    from sitl.generate import ring_starts
    params = load_scenario(SCENARIO).params
    n = DEMO_UAVS_PER_CORE * (os.cpu_count() or 1)
    for name, k in (("many.yaml", n), ("toomany.yaml", n + 1)):
        files[name] = yaml.safe_dump(dump_scenario_dict(name[:-5], params, ring_starts(k, params)))
    for name, content in files.items():
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
    return d


@pytest.mark.parametrize("argv,names", [pytest.param(a, n, id=i) for i, a, n in CASES])
def test_bad_input_is_refused_in_one_line(files, argv, names, tmp_path):
    args = [a.replace("{d}", str(files)).replace("{free}", str(free_udp_port())) for a in argv]
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-m", "companion.cli", *args], capture_output=True, text=True,
                       timeout=60, cwd=tmp_path, env=env)
    lines = r.stderr.splitlines()
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert names in lines[0], lines[0]
    assert "fix" in lines[0] or "usage" in lines[0], lines[0]
    # nothing flown: no outputs written where the command runs
    assert not (tmp_path / "out").exists() and not (tmp_path / "logs").exists()


def test_the_version_and_the_help_are_one_clean_answer():
    r = subprocess.run([sys.executable, "-m", "companion.cli", "--version"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and r.stdout.startswith("orbit-companion ") and not r.stderr
    r = subprocess.run([sys.executable, "-m", "companion.cli", "--help"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and "Exit status" in r.stdout
    for name in ("simulate", "demo", "sitl", "companion", "radio", "preflight", "envelope", "analyze", "replay"):
        assert name in r.stdout
