"""Monte Carlo campaigns of closed loops, in process or on Dask (see :func:`run_campaign`)."""
from .engine import run_campaign
from .spec import CONTROLLERS, CampaignSpec, RunTask, run_streams
from .summary import CampaignSummary, histogram, summarise
from .worker import ROW_FIELDS, RunContext

__all__ = ["CampaignSpec", "RunTask", "run_streams", "run_campaign", "RunContext", "summarise",
           "CampaignSummary", "histogram", "ROW_FIELDS", "CONTROLLERS"]
