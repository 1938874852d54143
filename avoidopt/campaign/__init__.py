"""Campaigns: many cases around a base scenario, on a process pool or Dask; Parquet rows."""

from avoidopt.campaign.run import Base, Summary, run_campaign, run_case
from avoidopt.campaign.spec import Campaign, CampaignSpec, Case, expand, load_campaign

__all__ = ["Base", "Campaign", "CampaignSpec", "Case", "Summary", "expand", "load_campaign",
           "run_campaign", "run_case"]
