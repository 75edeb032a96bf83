"""Advice channels: what happens to advice between the trainer's mouth and the agent."""

from dronecoach.channels.table import (
    NOTHING,
    AdviceChannel,
    ChannelTable,
    DirectChannel,
    TableChannel,
)

__all__ = ["NOTHING", "AdviceChannel", "ChannelTable", "DirectChannel", "TableChannel"]
