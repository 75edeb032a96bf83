"""The trainer's judges of a step (see `learning.trainer`), named once for config and code."""

from typing import Literal, get_args

Judge = Literal["outcome", "q_values"]
JUDGES: tuple[str, ...] = get_args(Judge)
