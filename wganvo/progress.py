"""Progress reporting without a UI dependency.

Long-running library functions take `progress: ProgressFn | None`, called with the number of
units just finished; the CLI (stages/) turns it into a rich progress bar. The library itself never
imports rich.
"""

from __future__ import annotations

from collections.abc import Callable

ProgressFn = Callable[[int], None]
