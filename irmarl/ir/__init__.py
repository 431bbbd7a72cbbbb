"""The indirect-reciprocity layer: reward transforms, reputation norms, the LLM evaluator."""

from irmarl.ir.norms import INITIAL, NORMS, Interactions, Norm, initial_reputations, make_norm
from irmarl.ir.transforms import TRANSFORMS, rescale_rewards

__all__ = ["INITIAL", "NORMS", "TRANSFORMS", "Interactions", "Norm", "initial_reputations", "make_norm",
           "rescale_rewards"]
