"""What every batched layer checks about its batch."""

from __future__ import annotations

import numpy as np

from swarm_env.errors import SwarmEnvError, field_error


def check_num_worlds(num_worlds: object) -> int:
    """``num_worlds`` as an int >= 1, else an error naming the field."""
    if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
        raise field_error("num_worlds", num_worlds, "an integer >= 1", SwarmEnvError)
    return int(num_worlds)
