import os
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("JSBSIM_DEBUG", "0")
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import subprocess

import pytest
import yaml

#: a small, fast scenario for the JSBSim end-to-end runs (R_o 400 m, 18 m/s, 0.15 rad/s)
SMALL_DEMO = {"name": "demo2", "circle": {"center_m": [0, 0], "radius_m": 400.0},
              "airframe": {"v_c_mps": 18.0, "v_min_mps": 15.0, "v_max_mps": 22.0, "omega_max_radps": 0.15,
                           "r_uav_m": 2.0},
              "coordination": {"clearance_c": 2.0, "safety_distance_m": 10.0},
              "sim": {"t_max_s": 400},
              "uavs": [{"id": 1, "x_m": 900.0, "y_m": 100.0, "theta_deg": 90.0},
                       {"id": 2, "x_m": -200.0, "y_m": -900.0, "theta_deg": 180.0}]}


@pytest.fixture(scope="session")
def recorded_demo(tmp_path_factory):
    """One `orbit demo` of SMALL_DEMO on JSBSim, run once for every test that reads its outputs."""
    d = tmp_path_factory.mktemp("demo")
    (d / "s.yaml").write_text(yaml.safe_dump(SMALL_DEMO))
    r = subprocess.run([sys.executable, "-m", "companion.cli", "demo", str(d / "s.yaml"), "--speedup", "10",
                        "--out", str(d / "out"), "--settle-s", "20", "--no-plots", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    return d / "out", r
