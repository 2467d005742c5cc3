"""The manual's controller runs as written: the first ```python block of docs/controllers.md and
of python/README.md, run by hil-bench in lockstep, holds the pendulum from 0.2 rad."""

import json
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
HIL_BENCH = pathlib.Path(os.environ.get("HIL_BENCH", ROOT / "target" / "debug" / "hil-bench"))


def python_blocks(readme: pathlib.Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", readme.read_text(), re.S)


@pytest.mark.parametrize(
    "readme", [ROOT / "docs" / "controllers.md", ROOT / "python" / "README.md"], ids=["docs/controllers", "python/README"]
)
def test_the_readme_controller_runs_as_written(readme: pathlib.Path, tmp_path: pathlib.Path) -> None:
    assert HIL_BENCH.exists(), f"{HIL_BENCH} is not built: cargo build --workspace (or set HIL_BENCH)"
    blocks = python_blocks(readme)
    assert blocks, f"{readme} has no python example"
    script = tmp_path / "controller.py"
    script.write_text(blocks[0])
    report, csv = tmp_path / "report.json", tmp_path / "run.csv"
    out = subprocess.run(
        [str(HIL_BENCH), "run", "--lockstep", "--x0", "0,0,0.2,0", "--duration", "5",
         "--controller-cmd", f"{sys.executable} {script}", "--report", str(report), "--csv", str(csv)],
        capture_output=True, text=True, timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    r = json.loads(report.read_text())
    assert r["outcome"] == "completed"
    assert r["controller"]["kind"] == "external"
    assert r["control"]["held"], r["control"]
    # Held upright: the last second (20 samples at 20 Hz) within 0.05 rad.
    rows = csv.read_text().splitlines()[1:]
    last_theta = [abs(float(row.split(",")[3])) for row in rows[-20:]]
    assert len(rows) == 100 and max(last_theta) < 0.05, last_theta
