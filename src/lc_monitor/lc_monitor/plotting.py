"""What every lcsim figure shares: axis labels with units, labels placed without overlaps.

matplotlib is only touched through the axes passed in (the callers import it lazily), so this
module costs nothing to import.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["OFFSETS", "label", "legend_below", "place_labels", "unit_ratio"]

#: Offsets (points) tried in turn for a label beside its point: right, above, left, below, the
#: diagonals, then further out (a thin leader line joins a label to its point).
OFFSETS: tuple[tuple[float, float], ...] = (
    (6, 4), (6, -12), (-6, 4), (-6, -12), (10, 12), (-10, 12), (10, -20), (-10, -20),
    (24, 0), (-24, 0), (20, 24), (-20, 24), (20, -32), (-20, -32), (40, 10), (-40, 10),
    (36, 40), (-36, 40), (36, -48), (-36, -48), (60, -10), (-60, -10),
)


def label(name: str, unit: str) -> str:
    """An axis label with its unit in brackets; ``[-]`` for a dimensionless quantity.

    Examples
    --------
    >>> label("position x", "m"), label("Re G(jω)", "")
    ('position x [m]', 'Re G(jω) [-]')
    """
    return f"{name} [{unit or '-'}]"


def unit_ratio(numerator: str, denominator: str) -> str:
    """The unit of ``numerator / denominator`` (``m/N``, ``(m/s)/N``; ``""`` if both are empty).

    Examples
    --------
    >>> unit_ratio("m", "N"), unit_ratio("rad/s", "N·m"), unit_ratio("", "")
    ('m/N', '(rad/s)/(N·m)', '')
    """
    if not numerator and not denominator:
        return ""

    def part(u: str) -> str:
        return f"({u})" if any(c in u for c in "/·") else u

    return f"{part(numerator or '1')}/{part(denominator or '1')}"


def _bbox(text: Any, renderer: Any) -> Any:
    from matplotlib.text import Text

    if hasattr(text, "update_positions"):  # an annotation: place its text first
        text.update_positions(renderer)
    # the text's own box: an annotation's extent includes its leader line, which may cross
    return Text.get_window_extent(text, renderer=renderer).expanded(1.04, 1.08)


def place_labels(ax: Any, points: Sequence[tuple[float, float]], texts: Sequence[str], *,
                 avoid: Sequence[Any] = (), **kwargs: Any) -> list[Any]:
    """Annotate ``points`` with ``texts``, each where it overlaps no text placed or listed.

    Call it after everything else of the figure is drawn (legend, titles, limits): it runs the
    figure's layout engine once and then fixes the layout.

    Every label tries :data:`OFFSETS` in turn and takes the first position whose box lies inside
    the axes and overlaps no other label, no text of ``avoid`` and no label of the axes' earlier
    calls; a label that fits nowhere is left out (a crowded locus keeps the labels it has room
    for, in the order given: pass the most important first).

    Parameters
    ----------
    ax
        The matplotlib axes (limits already set: placement is in display space).
    points
        ``(x, y)`` in data coordinates.
    texts
        One label per point.
    avoid
        Other text artists (annotations, titles) to keep clear of.
    **kwargs
        Passed to ``ax.annotate`` (fontsize, color, ...).

    Returns
    -------
    list
        The annotations placed (as many as fitted), in the order of ``points``.
    """
    fig = ax.figure
    if fig.get_layout_engine() is not None:
        # lay the figure out now and keep it so: a layout run after placing would move the axes
        # and bring the labels together again
        fig.canvas.draw()
        fig.set_layout_engine("none")
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer=renderer)
    taken = [_bbox(t, renderer) for t in avoid]
    taken += [_bbox(t, renderer) for t in getattr(ax, "_lcsim_labels", [])]
    placed: list[Any] = []
    for (x, y), text in zip(points, texts, strict=True):
        for dx, dy in OFFSETS:
            ann = ax.annotate(text, (x, y), xytext=(dx, dy), textcoords="offset points",
                              ha="left" if dx >= 0 else "right", va="bottom" if dy >= 0
                              else "top", annotation_clip=False,
                              arrowprops={"arrowstyle": "-", "lw": 0.5, "shrinkA": 0,
                                          "shrinkB": 2, "color": kwargs.get("color", "0.3")},
                              **kwargs)
            box = _bbox(ann, renderer)
            inside = (box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y0 >= frame.y0
                      and box.y1 <= frame.y1)
            if inside and not any(box.overlaps(b) for b in taken):
                taken.append(box)
                placed.append(ann)
                break
            ann.remove()
    ax._lcsim_labels = [*getattr(ax, "_lcsim_labels", []), *placed]
    return placed


def legend_below(ax: Any, ncol: int = 1, fontsize: float = 8) -> Any:
    """The axes' legend under the axes (outside the plot: it covers no curve and no label)."""
    return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=ncol,
                     fontsize=fontsize, frameon=False)
