"""The speed-against-accuracy benchmark (bench/tradeoff.py) as a tool: its quick run writes
a complete, self-consistent report.  No timing is asserted, only that every number is there,
finite, and means what it says."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from rasterjit.render import LINES, PRECISIONS, REFERENCE, SAMPLES, SHADINGS, SHADOWS

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "bench" / "tradeoff.py"
BASELINE = dict(shading="bilinear", precision="float64", samples=1, lines="bresenham",
                shadows="polygon")
FASTEST = dict(shading="flat", precision="float32", samples=1, lines="bresenham", shadows="polygon")
CHOICES = dict(shading=SHADINGS, precision=tuple(PRECISIONS), samples=SAMPLES, lines=LINES,
               shadows=SHADOWS)


def expected_configs() -> dict[str, dict]:
    """baseline, every single-factor change from it, fastest, reference."""
    out = {"baseline": BASELINE}
    for key, values in CHOICES.items():
        for v in values:
            if v != BASELINE[key]:
                out[f"{key}={v}"] = {**BASELINE, key: v}
    out["fastest"] = FASTEST
    out["reference"] = dict(REFERENCE)
    return out


def _run(out: Path, prelude: str = "") -> subprocess.CompletedProcess:
    code = (f"{prelude}\nimport runpy, sys\nsys.argv = [{str(SCRIPT)!r}, '--quick', '--out', "
            f"{str(out)!r}, '--no-progress']\nrunpy.run_path({str(SCRIPT)!r}, run_name='__main__')")
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("tradeoff")
    p = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--out", str(out), "--no-progress"],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    data = json.loads((out / "tradeoff.json").read_text())
    md = (out / "tradeoff.md").read_text()
    return out, data, md, p


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def test_defaults_match_render():
    """The benchmark's baseline is render()'s defaults."""
    import inspect

    from rasterjit import render
    params = inspect.signature(render).parameters
    assert {k: params[k].default for k in BASELINE} == BASELINE


def test_every_configuration_with_finite_numbers(quick):
    _, data, _, _ = quick
    assert data["sizes"] == ["160x128"]
    rows = data["main"]["160x128"]
    assert set(rows) == set(expected_configs())
    for name, cfg in expected_configs().items():
        assert data["configs"][name] == cfg, name
        r = rows[name]
        assert _finite(r["ms"]) and r["ms"] > 0, name
        assert set(r["scene_median_ms"]) == {"seed", "low_light", "close_up", "wide_ground"}
        assert all(_finite(v) and v > 0 for v in r["scene_median_ms"].values()), name
        e = r["errors"]
        for key in ("max_abs", "mean_abs", "mse", "differ_share", "shadow_iou"):
            assert _finite(e[key]), (name, key, e[key])
        # PSNR is null exactly when the pictures are identical (infinite PSNR)
        assert (e["psnr_db"] is None) == (e["mse"] == 0), (name, e)
        if e["psnr_db"] is not None:
            assert _finite(e["psnr_db"]) and e["psnr_db"] > 0
        c = data["compile"][name]
        assert _finite(c["compile_s"]) and c["compile_s"] >= 0, name
    for name, raw in data["raw"]["160x128"].items():
        for scene, rec in raw.items():
            assert len(rec["samples_ms"]) == data["repeats"]["160x128"], (name, scene)
            assert all(_finite(v) and v > 0 for v in rec["samples_ms"])
            assert _finite(rec["first_call_ms"])


def test_reference_against_itself_is_exact(quick):
    _, data, _, _ = quick
    e = data["main"]["160x128"]["reference"]["errors"]
    assert e["max_abs"] == 0 and e["mean_abs"] == 0 and e["mse"] == 0
    assert e["differ_share"] == 0 and e["psnr_db"] is None
    assert e["shadow_iou"] == 1.0
    # the comparison had something to compare: the scenes show ground and shadows
    assert e["ground_both"] > 0 and e["shadow_union"] > 0


def test_errors_are_non_negative_and_bounded(quick):
    _, data, _, _ = quick
    for name, r in data["main"]["160x128"].items():
        e = r["errors"]
        assert 0 <= e["max_abs"] <= 255, name
        assert 0 <= e["mean_abs"] <= e["max_abs"], name
        assert 0 <= e["mse"] <= 255 ** 2, name
        assert 0 <= e["differ_share"] <= 1, name
        assert 0 <= e["shadow_iou"] <= 1, name
        assert 0 <= e["shadow_inter"] <= e["shadow_union"] <= e["ground_both"], name
    # some configuration actually differs from the reference (the metrics are not all zero)
    assert max(r["errors"]["mean_abs"] for r in data["main"]["160x128"].values()) > 0


def test_lines_only_is_measured_and_runs_only_the_line_stage(quick):
    _, data, _, _ = quick
    lo = data["lines_only"]["160x128"]
    assert set(lo) == {"baseline", "fastest", "reference"}
    for name, r in lo.items():
        assert _finite(r["ms"]) and _finite(r["seed_ms"]), name
        assert not {"raster_gouraud", "raster_flat", "raster_exact", "fill_shadow", "shadow_rays",
                    "post"} & set(r["stages"]), (name, r["stages"])
    assert lo["baseline"]["stages"] == ["draw_lines"]


def test_machine_is_recorded(quick):
    _, data, _, _ = quick
    m = data["machine"]
    for key in ("cpu", "cores", "numba", "numpy", "date", "threads"):
        assert m[key], key
    assert data["threads"] == m["threads"]


def test_markdown_has_a_row_per_configuration(quick):
    _, data, md, _ = quick
    rows = [line for line in md.splitlines() if line.startswith("| 160x128 | ")]
    for name in expected_configs():
        label = name if "=" in name else f"{name} ("
        hits = [r for r in rows if r.split(" | ")[1].startswith(label)]
        assert hits, f"no row for {name} in the Markdown table"
    assert any("lines-only" in r for r in rows)
    # the main table's header names every reported quantity
    header = next(line for line in md.splitlines() if line.startswith("| size | configuration"))
    for col in ("ms/frame", "compile", "max |Δ|", "mean |Δ|", "PSNR", "differ", "IoU"):
        assert col in header, col


def test_plot_written_when_matplotlib_is_installed(quick):
    out, _, _, _ = quick
    pytest.importorskip("matplotlib")
    png = out / "tradeoff.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_without_matplotlib_the_tables_are_still_written(tmp_path):
    p = _run(tmp_path, prelude="import sys; sys.modules['matplotlib'] = None")
    assert p.returncode == 0, p.stderr[-3000:]
    assert "matplotlib is not installed" in p.stderr
    assert (tmp_path / "tradeoff.json").exists() and (tmp_path / "tradeoff.md").exists()
    assert not (tmp_path / "tradeoff.png").exists()


def test_the_benchmark_runs_as_a_module_of_the_checkout():
    p = subprocess.run([sys.executable, "-m", "bench.tradeoff", "--help"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    for flag in ("--quick", "--sizes", "--repeats", "--out"):
        assert flag in p.stdout


def test_renders_are_timed_as_a_user_calls_them(monkeypatch):
    """Each timed sample is a batch of consecutive renders of one configuration after an
    untimed one, and render() is called without ``threads`` (it picks one thread for an LCD
    frame, as a user's call does): a render timed alone or in a short batch just after other
    configurations, or forced onto two threads, reads 2x slower than a user's loop at
    160x128."""
    sys.path.insert(0, str(ROOT))
    from bench import tradeoff
    import rasterjit

    calls = []
    real = tradeoff.render

    def recording(scene, **kw):
        calls.append(kw)
        return real(scene, **kw)
    monkeypatch.setattr(tradeoff, "render", recording)
    scene = rasterjit.demo_scene()
    ref = real(scene.with_size(40, 32), **REFERENCE)
    configs = {"baseline": BASELINE, "fastest": FASTEST}
    out = tradeoff.run_block(scene, "seed", (40, 32), configs, 2, ref, tradeoff.Progress(1, False))
    assert calls and all("threads" not in kw for kw in calls)
    for name in configs:
        n = out[name]["batch"]
        assert 1 <= n <= tradeoff.BATCH_MAX
        assert len(out[name]["samples_ms"]) == 2
    # warm-up and three calibration renders, then an untimed and `batch` timed renders a sample
    per_config = {name: sum(kw == cfg for kw in calls) for name, cfg in configs.items()}
    assert per_config == {name: 4 + 2 * (1 + out[name]["batch"]) for name in configs}
    assert tradeoff._batch_size(10.0) == 1 and tradeoff._batch_size(1e-9) == tradeoff.BATCH_MAX
