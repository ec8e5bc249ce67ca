"""Progress bars whose ETA starts after the first, compiling, steps.

On a first run numba compiles the kernels (about 20 s) inside the first ticks of a flight and
the first point of each worker of a sweep; a rate measured over those steps makes the ETA
minutes too long. A bar starts with :data:`WARMUP_FORMAT` (no rate or ETA) and switches to
tqdm's usual format at :func:`rate_from_here`, from which on the rate counts only the later
steps.
"""

from __future__ import annotations

from typing import Any, Final

__all__ = ["WARMUP_FORMAT", "rate_from_here"]

#: The bar's format until :func:`rate_from_here`: counts and elapsed time, no rate or ETA.
WARMUP_FORMAT: Final = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}, ETA soon]"


def rate_from_here(bar: Any) -> None:
    """Show the rate and ETA of ``bar`` (a tqdm bar) from now on, measured on later steps only.

    The count and the elapsed time shown are kept; a disabled bar is left alone.

    Examples
    --------
    >>> import io
    >>> from tqdm import tqdm
    >>> bar = tqdm(total=10, file=io.StringIO(), bar_format=WARMUP_FORMAT)
    >>> _ = bar.update(3)  # returns whether it redrew, which depends on the clock
    >>> rate_from_here(bar)
    >>> bar.n, bar.bar_format is None
    (3, True)
    """
    if bar.disable:
        return
    done, elapsed = bar.n, bar.format_dict["elapsed"]
    bar.bar_format = None
    bar.reset()  # forgets the rate of the compiling steps
    bar.n = bar.last_print_n = done
    bar.start_t -= elapsed  # the elapsed time shown still counts from the start
    bar.refresh()
