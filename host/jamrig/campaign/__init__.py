"""Campaigns: the TOML file (validated), the plan of cycles, and the runner that executes it."""

from jamrig.campaign.config import Campaign, CampaignError, load_campaign, parse_campaign
from jamrig.campaign.plan import PlannedCycle, make_plan

__all__ = ["Campaign", "CampaignError", "PlannedCycle", "load_campaign", "make_plan", "parse_campaign"]
