"""The tuning loss's old home: `eval.tune_loss` is `eval.tune.loss` (the same module object)."""

import sys

from eval.tune import loss as _loss

sys.modules[__name__] = _loss
