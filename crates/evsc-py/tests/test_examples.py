"""The README's Python examples and the scripts in examples/python run as documented."""

import re
import subprocess
import sys

import pyarrow.parquet as pq

from conftest import REPO


def readme_blocks():
    text = (REPO / "README.md").read_text()
    section = text.split("\n## Python", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_readme_examples_run(tmp_path, monkeypatch):
    blocks = readme_blocks()
    assert len(blocks) == 2, "the 10-line example and the Ray example"
    monkeypatch.chdir(tmp_path)
    import ray

    try:
        for code in blocks:
            exec(compile(code, "README.md", "exec"), {})
    finally:
        ray.shutdown()
    stored = pq.read_table(tmp_path / "runs.parquet").to_pandas()
    assert len(stored) == 27 and stored.error.isna().all()


def test_the_controller_drives_commonroads_car():
    r = subprocess.run([sys.executable, str(REPO / "examples/python/commonroad_loop.py")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    lines = {l.split()[0]: l for l in r.stdout.splitlines()}
    # Without control the BMW spins in the sine with dwell at 6.5 A; with evsc's controller it does not.
    assert "spun True" in lines["off"] and "spun False" in lines["adaptive"], r.stdout


def test_the_monte_carlo_example_on_a_local_ray_cluster(tmp_path):
    out, png = tmp_path / "mc.parquet", tmp_path / "mc.png"
    args = [sys.executable, str(REPO / "examples/python/failure_vs_mu.py"), "--n", "2", "--mu", "0.4,0.9",
            "--controllers", "off,esc", "--out", str(out), "--png", str(png)]
    r = subprocess.run(args, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000 and len(pq.read_table(out)) == 2 * 2 * 2
    # The lane change on ice fails for every car; on a dry road the cars pass it.
    table = r.stdout.split("controller")[1].split(" runs in ")[0].splitlines()[2:-1]
    rows = {float(l.split()[0]): [float(x) for x in l.split()[1:]] for l in table}
    assert rows[0.4] == [1.0, 1.0] and rows[0.9] == [0.0, 0.0], r.stdout
