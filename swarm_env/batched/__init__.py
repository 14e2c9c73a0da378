"""The batched world, B independent worlds of one scenario stepped as array operations over
(world, node, link). Built layer by layer on the single env's formulas; so far the radio
(`swarm_env.batched.radio.BatchedRadioModel`)."""

from swarm_env.batched.radio import BatchedRadioModel, BatchedRadioState, check_num_worlds

__all__ = ["BatchedRadioModel", "BatchedRadioState", "check_num_worlds"]
