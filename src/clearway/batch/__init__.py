"""Batch runs and evaluation over many inputs, on Ray (extra ``ray``) or serially.

* :mod:`.inputs` — the work items (:class:`BatchInput`) and their output folder names;
* :mod:`.work` — what one worker does with one item, without Ray: a run (:class:`RunWorker`, models loaded
  once, pipeline reset per input, outputs written atomically) or an evaluation (:class:`EvalWorker`);
* :mod:`.scheduler` — the driver: a pool of Ray actors (or the serial loop), retries, progress, Ctrl-C;
* :mod:`.report` — the merged report, the same for the Ray and the serial path.
"""

from .inputs import BatchInput, plan_inputs
from .report import ItemOutcome

__all__ = ["BatchInput", "ItemOutcome", "plan_inputs"]
