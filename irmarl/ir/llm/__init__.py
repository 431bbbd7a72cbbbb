"""LLM reputation evaluator: the ``llm`` norm (see docs/llm.md).

    from irmarl.ir.llm import LLMConfig, make_llm_norm
    norm = make_llm_norm(LLMConfig(), fallback_threshold=1.0)
    reputations = norm(data)          # (E, N) in [0, 1], like every norm
    norm.stats(); norm.last_reasons; norm.close()

Importing this package loads no model and needs no optional dependency; the
embedded backend imports ``xllamacpp`` only inside its server process.
"""

from irmarl.ir.llm.config import BACKENDS, SCORINGS, LLMConfig
from irmarl.ir.llm.norm import LLMNorm, make_llm_norm

__all__ = ["BACKENDS", "SCORINGS", "LLMConfig", "LLMNorm", "make_llm_norm"]
