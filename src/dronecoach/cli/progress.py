"""Progress bars shared by the command groups."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def rich_progress(disable: bool = False) -> Iterator[Callable[[str, int, int], None]]:
    """A `progress(description, done, total)` callback drawing rich progress bars (none when
    `disable`; messages still print)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    console = Console(stderr=True)
    bars: dict[str, int] = {}
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=False,
        disable=disable,
    ) as prog:

        def update(description: str, done: int, total: int) -> None:
            if total <= 0:
                console.print(f"[yellow]{description}[/]", highlight=False)
                return
            if description not in bars:
                bars[description] = prog.add_task(description, total=total)
            prog.update(bars[description], completed=done, total=total)

        yield update


def agents_progress(console, disable: bool):
    """The bar of trained agents that `run` and `claims` draw (description, bar, done/total
    "agents", elapsed)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("agents"),
        TimeElapsedColumn(),
        console=console,
        disable=disable,
    )
