"""The indirect-reciprocity layer: reward transforms, reputation norms, the LLM evaluator.

Nothing here knows about training or an env: a transform maps rewards and
reputations to rescaled rewards, a norm maps finished interactions to the next
reputations (:mod:`irmarl.ir.norms`), and :func:`irmarl.ir.factory.make_norm`
builds any norm by name.
"""

from irmarl.ir.norms import INITIAL, NORMS, Interactions, Norm, Rationale, initial_reputations, rule_norm
from irmarl.ir.transforms import TRANSFORMS, rescale_rewards

__all__ = ["INITIAL", "NORMS", "TRANSFORMS", "Interactions", "Norm", "Rationale", "initial_reputations",
           "rescale_rewards", "rule_norm"]
