"""Campaigns on a real Dask cluster: tasks carry the scenario, never a path.

The scheduler and the workers are separate processes started in folders of their own, as
a user would start them, so that a task that needs a file only the client can read fails
here as it would on another machine.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
import yaml

from avoidopt._resources import data_dir
from avoidopt.campaign import Base, load_campaign, run_campaign, run_case
from avoidopt.errors import CampaignError
from tests.campaign.cluster import BIN, start_cluster
from tests.conftest import ROOT


def _city_block(folder: Path) -> Path:
    """city-block.yaml with its GeoJSON and a copy of the aircraft file beside it."""
    folder.mkdir(parents=True)
    shutil.copy(ROOT / "scenarios" / "city-block.geojson", folder)
    shutil.copy(data_dir("models") / "b767-300.yaml", folder / "my-767.yaml")
    data = yaml.safe_load((ROOT / "scenarios" / "city-block.yaml").read_text())
    data["aircraft"] = "my-767.yaml"  # a file relative to the scenario, not a built-in
    path = folder / "city-block.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _campaign(folder: Path, grid: dict) -> Path:
    path = folder / "campaigns" / "c.yaml"
    path.parent.mkdir(parents=True)
    path.write_text(yaml.safe_dump({"name": "cluster", "base": "../scene/city-block.yaml",
                                    "grid": grid}))
    return path


def test_a_task_reads_no_file(tmp_path):
    base = Base.load(str(_city_block(tmp_path / "scene")))
    shutil.rmtree(tmp_path / "scene")  # nothing left to read: the task carries it all
    row = run_case(base, {"initial_state.chi_deg": 1.0}, 0, "k0")
    assert row["status"] == "optimal", row.get("message")
    assert row["certificate_passed"]


def test_first_cases_failing_alike_stop_the_run(tmp_path):
    _city_block(tmp_path / "scene")
    camp = load_campaign(_campaign(tmp_path, {"initial_state.V_mps": [-5.0, -6.0, -7.0, -8.0,
                                                                         -9.0]}))
    with pytest.raises(CampaignError, match="first 3 cases all failed the same way "
                                            r"\(input_error\).*V_mps"):
        run_campaign(camp, tmp_path / "out")
    assert not list((tmp_path / "out" / "parts").glob("*.parquet"))  # a rerun redoes them


def test_campaign_on_a_scheduler_and_workers_started_elsewhere(tmp_path):
    client_dir = tmp_path / "client"
    _city_block(client_dir / "scene")
    campaign = _campaign(client_dir, {"initial_state.chi_deg": [-2.0, 0.0, 2.0, 4.0]})
    procs: list[subprocess.Popen] = []
    try:
        address = start_cluster(tmp_path, 2, {**os.environ, "AVOIDOPT_CODEGEN": "off"}, procs,
                                poll_s=0.1)
        res = subprocess.run([str(BIN / "avoidopt"), "batch", str(campaign.relative_to(
            client_dir)), "--scheduler", address, "-o", "out", "--json"], cwd=client_dir,
            capture_output=True, text=True, timeout=600,
            env={**os.environ, "AVOIDOPT_CODEGEN": "off"})
        assert res.returncode == 0, res.stderr
        info = json.loads(res.stdout)
        assert info["workers"] == 2
        assert info["ran"] == 4 and info["statuses"] == {"optimal": 4}, info
        df = pd.read_parquet(client_dir / "out" / "results.parquet")
        assert df["certificate_passed"].all()
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
