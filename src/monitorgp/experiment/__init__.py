"""Experiments: run specifications, the results store, and (later) grids and executors."""

from .runs import RunSpec, advance, retest, run_stored
from .store import RunRecord, Store, StoreError

__all__ = ["RunRecord", "RunSpec", "Store", "StoreError", "advance", "retest", "run_stored"]
