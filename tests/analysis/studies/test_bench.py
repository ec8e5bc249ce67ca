"""analysis.studies.bench: progress lines on stderr, the JSON alone on stdout."""

from __future__ import annotations

import pytest


def test_bench_reports_progress_on_stderr_only(monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    import analysis.studies.bench as bench

    def fake_case(cfg, n_runs, repeats):  # the timing itself is not under test here
        return {"rtf": 1.0 if cfg.flock.n_drones < 1000 else (1.5 if cfg.shield.enabled else 2.0),
                "drone_seconds_per_second": 1.0}

    monkeypatch.setattr(bench, "bench_case", fake_case)
    stream = io.StringIO()
    out = bench.run_bench(quick=True, repeats=1, stream=stream)
    lines = stream.getvalue().splitlines()
    assert [ln.split(":")[0] for ln in lines] == [f"bench case {i}/5" for i in (1, 2, 3, 4, 5)]
    assert "1000 drones" in lines[3] and "1000x1-shield" in lines[4]
    assert "15x64" in lines[1] and len(out["cases"]) == 5
    assert out["cases"][-1]["rtf_vs_no_shield"] == 0.75  # the shield case's rtf over 1000x1's
    assert "rtf_vs_no_shield" not in out["cases"][3]
    quiet = io.StringIO()
    bench.run_bench(quick=True, repeats=1, progress=False, stream=quiet)
    assert quiet.getvalue() == ""
