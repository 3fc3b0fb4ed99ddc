"""Monte Carlo campaigns of closed loops, in process or on Dask (see :func:`run_campaign`)."""
from .engine import CampaignIncomplete, CampaignInterrupted, SchedulerUnreachable, run_campaign
from .lock import DirectoryLocked
from .spec import CONTROLLERS, CampaignSpec, RunTask, run_streams
from .summary import CampaignSummary, histogram, summarise
from .worker import ROW_FIELDS, RunContext

__all__ = ["CampaignSpec", "RunTask", "run_streams", "run_campaign", "RunContext", "summarise",
           "CampaignSummary", "histogram", "ROW_FIELDS", "CONTROLLERS", "CampaignIncomplete",
           "CampaignInterrupted", "SchedulerUnreachable", "DirectoryLocked"]
