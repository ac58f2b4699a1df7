"""helictl.paper runs the helictl program and maps its exit codes to the exceptions."""

from __future__ import annotations

import pytest

import helictl


def test_paper_writes_the_report(helictl_bin, tmp_path, monkeypatch):
    monkeypatch.setenv("HELICTL_BIN", helictl_bin)
    out = helictl.paper(tmp_path / "paper", set=["sim.duration=0.3"])
    assert (out / "report.html").is_file() and (out / "fig3.png").is_file()
    with pytest.raises(helictl.ScenarioError, match="quantizer.epsilon"):
        helictl.paper(tmp_path / "bad", set=["quantizer.epsilon=2"])


def test_paper_without_the_program_says_how_to_get_it(monkeypatch):
    monkeypatch.setenv("HELICTL_BIN", "")
    monkeypatch.setenv("PATH", "")
    with pytest.raises(helictl.RunError, match="HELICTL_BIN"):
        helictl.paper("unused")
