"""Built-in data is found from any working directory (as after ``pip install .``)."""

from __future__ import annotations

import json
import subprocess
import sys

SCRIPT = """
import json
from da3c_opt.problems import builtin_problems, load
from da3c_opt.robots import builtin_names, load as load_robot
from da3c_opt.experiments.e5 import load_config
from da3c_opt.team.scenario import load_scenario
from da3c_opt.sweep import load_spec
out = {
    "problems": [load(p).name for p in builtin_problems()],
    "robots": [load_robot(n).n for n in builtin_names()],
    "scenarios": [load_scenario(n).duration for n in ("e2", "e3", "e4")],
    "e5": load_config().duration,
    "spec": load_spec("capability_planar").target,
}
print(json.dumps(out))
"""


def test_builtin_data_loads_outside_the_repo(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(out["problems"]) >= 6
    assert out["robots"] == [4, 4, 4, 7, 7, 9]
    assert all(d > 0 for d in out["scenarios"]) and out["e5"] > 0
    assert out["spec"] == "capability"
