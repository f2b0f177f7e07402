"""Automatic attempts: when a cloud is refused for a reason another neighbourhood size (or, on
the fast path, a larger subsample) could fix, the next candidate is tried, in order of expected
success, within about :data:`TIME_FACTOR` times the time of the first attempt.

An explicit ``k`` from the user means exactly that k: then there is one attempt. The final
error names every setting that was tried and why each was refused.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from .errors import DisconnectedGraphError, InputError, TorusMeshError

__all__ = ["Attempt", "AttemptLog", "TIME_FACTOR", "MIN_ATTEMPTS", "MIN_ATTEMPTS_THIN",
           "K_CANDIDATES", "SUBSAMPLE_CANDIDATES",
           "SECTOR_POSITION", "SECTOR_K", "SUBSAMPLE_POINTS_AROUND", "WHOLE_CLOUD_FRACTION",
           "TUBE_WINDING_AROUND", "TUBE_WINDING_MIN_AROUND", "TUBE_WINDING_MAX_POINTS",
           "subsample_floor", "candidates", "thin_loop_first", "with_tube_winding",
           "run_attempts"]

#: New attempts start only while the total stays within about this many first-attempt times.
TIME_FACTOR = 3.0
#: ... but at least this many are made: a refused attempt often stops early (at the loop test
#: or the first triangulation), so its time underestimates that of one that meshes.
MIN_ATTEMPTS = 4
#: ... but only this many for a cloud whose thin loop the estimate finds under-sampled (the
#: default and k = 8, see :func:`thin_loop_first`): those are refused on the time budget, which
#: does not depend on the load of the machine as a wall-clock threshold would.
MIN_ATTEMPTS_THIN = 2
#: Neighbourhood sizes in order of expected success: the default, then larger neighbourhoods
#: (noise, trajectory strands far apart, sparse rows), then smaller ones (thin loops), then more.
K_CANDIDATES = (10, 14, 8, 12, 18, 6)
#: Where the sector graph (edges in every direction of the tangent plane: strands sampled
#: far apart) enters the automatic list, and with which k.
SECTOR_POSITION, SECTOR_K = 2, 10
#: Fast path: subsample sizes; a thin loop needs more subsample points to be resolved.
SUBSAMPLE_CANDIDATES = (1500, 3000, 5000)
#: Points around the thinner loop that the fast path's subsample should keep: the exact method
#: needs about 9 (:data:`torus_core.homology.POINTS_AROUND_NEEDED`), plus a margin for the
#: subsample's coarser, less even spacing. A thin torus whose estimate
#: (:func:`torus_core.homology.thin_loop_estimate`) says the default subsample keeps fewer
#: starts at the size that keeps this many.
SUBSAMPLE_POINTS_AROUND = 10.0
#: A subsample that would need more than this fraction of the cloud is no cheaper than the
#: cloud itself: the exact path then runs on every point (CR3BP tori at 2 % amplitude and 10^4
#: points, about 12 points around the thin loop: refused by every subsample, meshed exactly).
WHOLE_CLOUD_FRACTION = 0.6
#: A refused tube-like cloud whose thin-loop estimate is below this many points around tries
#: the tube winding (:mod:`torus_core.tube_winding`) next: random samples of thin tori at
#: 9-14 points around, whose minimum cycle basis holds several copies of the thin loop among
#: its short cycles. Above it the loop is resolved by the graph and its frames would not
#: cover the cross-section (:data:`torus_core.tube_winding.FRAME_NEIGHBOURS_MAX`).
TUBE_WINDING_AROUND = 17.0
#: ... and at least this many (the under-sampled refusal stays below: the winding meshes some
#: clouds at 7.7-7.8 around, 2 of 3 seeds, not reliably).
TUBE_WINDING_MIN_AROUND = 8.5
#: ... on clouds up to this size (it runs the minimum cycle basis on every point).
TUBE_WINDING_MAX_POINTS = 10000


@dataclass(frozen=True)
class Attempt:
    """One setting of the pipeline: neighbours per point, the graph
    (:func:`torus_core.graph.knn_graph` kind) and (fast path) the subsample size."""

    k: int
    subsample: int | None = None
    graph: str = "knn"
    #: the short cycles' periods from their winding around a thin tube
    #: (:mod:`torus_core.tube_winding`) instead of zero
    tube_winding: bool = False

    def label(self) -> str:
        return f"k={self.k}" + (" sector graph" if self.graph != "knn" else "") + \
            (" tube winding" if self.tube_winding else "") + \
            (f", subsample {self.subsample}" if self.subsample else "")


@dataclass
class AttemptLog:
    """What was tried: (attempt, seconds, refusal message or None on success)."""

    entries: list = field(default_factory=list)

    def as_list(self) -> list:
        return [{"k": a.k, "graph": a.graph, "subsample": a.subsample,
                 **({"tube_winding": True} if a.tube_winding else {}), "seconds": round(t, 3),
                 "refused": None if why is None else why} for a, t, why in self.entries]

    def labels(self) -> str:
        return ", ".join(a.label() for a, _, _ in self.entries)

    def summary(self) -> str:
        return "; ".join(f"{a.label()}: {_short(why)}" for a, _, why in self.entries if why)


def _short(message, limit=160):
    m = " ".join(str(message).split())
    return m if len(m) <= limit else m[:limit - 3] + "..."


def subsample_floor(points_around, n_points):
    """Smallest fast-path subsample that keeps :data:`SUBSAMPLE_POINTS_AROUND` points around
    the thinner loop, given the whole cloud's estimate ``points_around`` (None: not a thin tube,
    no floor). Returns None (the default sizes do), an int, or ``n_points`` when the subsample
    would need more than :data:`WHOLE_CLOUD_FRACTION` of the cloud (then: the exact path)."""
    if points_around is None or points_around <= 0:
        return None
    # points around a loop scale like sqrt(count) at a fixed shape
    size = int(n_points * (SUBSAMPLE_POINTS_AROUND / points_around) ** 2)
    if size <= SUBSAMPLE_CANDIDATES[0]:
        return None
    return n_points if size > WHOLE_CLOUD_FRACTION * n_points else size


def candidates(k, fast, min_subsample=None, n_points=None) -> list[Attempt]:
    """Settings to try, best first. ``k`` None: the automatic list; else exactly that k (on the
    fast path still with growing subsamples, which do not change the user's k).

    ``min_subsample`` (fast path, from :func:`subsample_floor`): the smallest subsample worth
    meshing; ``n_points`` or more: the exact path on the whole cloud (settings without a
    subsample)."""
    ks = list(K_CANDIDATES) if k is None else [int(k)]
    if fast and min_subsample is not None and n_points is not None and \
            min_subsample >= n_points:
        # the exact path on every point first (strand- and grid-sampled clouds resolve the thin
        # loop there), then the default subsamples: a well-spaced subsample is more even than
        # a random cloud, whose kNN graph can have holes as long as the thin loop
        exact = candidates(k, False)
        return exact[:1] + candidates(k, True)[1:3] + exact[1:]
    if not fast:
        out = [Attempt(kk) for kk in ks]
        if k is None:
            out.insert(SECTOR_POSITION, Attempt(SECTOR_K, graph="sectors"))
        return out
    # the subsample first (a thin loop needs more subsample points), then k
    sizes = list(SUBSAMPLE_CANDIDATES)
    if min_subsample is not None:
        limit = n_points or max(sizes + [min_subsample])
        sizes = [min_subsample] + [s for s in sizes if s > 1.3 * min_subsample]
        sizes += [min(limit, 2 * sizes[0])] * (3 - len(sizes))
    # a "subsample" of most of the cloud is the exact path on all of it (no subsample)
    whole = min_subsample is not None and n_points is not None
    first, big, bigger = (None if whole and s > WHOLE_CLOUD_FRACTION * n_points else s
                          for s in (sizes[0], sizes[1], sizes[-1]))
    out = [Attempt(ks[0], first), Attempt(ks[0], big)]
    out += [Attempt(kk, big) for kk in ks[1:2]] + [Attempt(ks[0], bigger)]
    out += [Attempt(kk, big) for kk in ks[2:3]] + [Attempt(kk, bigger) for kk in ks[1:]]
    seen, uniq = set(), []
    for a in out:
        if a not in seen:
            seen.add(a)
            uniq.append(a)
    return uniq


def thin_loop_first(settings, default_k=K_CANDIDATES[0]):
    """The remaining ``settings`` with the smaller neighbourhoods (``8 <= k < default_k``) first:
    for a torus whose thin loop is barely sampled, a smaller graph does not reach across the
    tube (measured: CR3BP tori at 8-9 points around that meshed did so at k = 8, after k = 10,
    14 and the sector graph). Stable otherwise."""
    return sorted(settings, key=lambda s: not 8 <= s.k < default_k)


def with_tube_winding(settings, points_around, n_points, k=K_CANDIDATES[0],
                      product_like=False):
    """The remaining ``settings`` with the tube winding at ``k`` first, when the refused cloud
    is a tube with :data:`TUBE_WINDING_MIN_AROUND` to :data:`TUBE_WINDING_AROUND` points
    around (``points_around``; None: not tube-like), or is no tube but ``product_like``
    (:func:`torus_core.tube_winding.product_frames`), and has at most
    :data:`TUBE_WINDING_MAX_POINTS` points; else unchanged. None of the other settings
    resolves a random thin tube at 9-14 points around (measured: k = 6-20, the sector graph,
    well-spaced subsamples on the grid's ``thin rho=0.05``), nor the standard map's
    product-like torus at 500 points (k = 5-8, the sector graph)."""
    if n_points > TUBE_WINDING_MAX_POINTS:
        return list(settings)
    tube = points_around is not None and \
        TUBE_WINDING_MIN_AROUND <= points_around < TUBE_WINDING_AROUND
    if not (tube or (points_around is None and product_like)):
        return list(settings)
    return [Attempt(k, tube_winding=True)] + list(settings)


def run_attempts(attempt_fn, settings, n_points, time_factor=TIME_FACTOR, automatic_k=True,
                 hopeless=None, replan=None):
    """Call ``attempt_fn(setting)`` for the settings in order until one returns.

    Retried: every TorusMeshError but InputError (a bad option stays bad). A disconnected graph
    moves on to the candidates with a larger k, first the smallest k that connects it (when
    ``automatic_k``: the user did not fix k). ``hopeless`` : optional callable(error) -> an
    exception to raise instead of trying further (e.g. a cloud too sparse for any k), or None.
    ``replan`` : optional callable(error, remaining settings) -> (remaining settings, minimum
    number of attempts), called after the first refusal (e.g. :func:`thin_loop_first` and
    :data:`MIN_ATTEMPTS_THIN` for an under-sampled thin loop). Returns (result, AttemptLog). Raises the
    first attempt's error type with a message that lists what was tried.
    """
    log = AttemptLog()
    start = time.perf_counter()
    first_error = None
    first_seconds = None
    min_attempts = MIN_ATTEMPTS
    todo = [s for s in settings if s.k < n_points]
    i = 0
    while i < len(todo):
        setting = todo[i]
        t0 = time.perf_counter()
        try:
            result = attempt_fn(setting)
        except InputError:
            raise
        except TorusMeshError as e:
            dt = time.perf_counter() - t0
            log.entries.append((setting, dt, str(e)))
            first_error = first_error or e
            first_seconds = first_seconds or dt
            verdict = hopeless(e) if hopeless is not None and len(log.entries) == 1 else None
            if verdict is not None:
                verdict.attempts = log
                raise verdict from None
            if replan is not None and len(log.entries) == 1 and automatic_k:
                rest, min_attempts = replan(e, todo[i + 1:])
                todo = todo[:i + 1] + list(rest)
            if isinstance(e, DisconnectedGraphError):
                # only a larger k can connect it; the smallest that does comes first
                larger = [s for s in todo[i + 1:] if s.k > setting.k]
                k_min = getattr(e, "connecting_k", None)
                if k_min is not None and k_min < n_points and all(s.k != k_min for s in larger) \
                        and automatic_k:
                    larger.insert(0, Attempt(k_min, setting.subsample))
                larger.sort(key=lambda s: s.k < (k_min or 0))  # stable: connecting ones first
                todo = todo[:i + 1] + larger
            elapsed = time.perf_counter() - start
            mean = elapsed / len(log.entries)
            if i + 1 < len(todo) and len(log.entries) >= min_attempts and \
                    elapsed + mean > time_factor * 1.1 * first_seconds:
                break
            i += 1
            continue
        log.entries.append((setting, time.perf_counter() - t0, None))
        return result, log
    if first_error is None:
        raise InputError(f"no usable neighbourhood size for {n_points} points")
    if len(log.entries) == 1:
        first_error.attempts = log
        raise first_error
    err = type(first_error)(f"{first_error} [tried {len(log.entries)} settings, all refused: "
                            f"{log.summary()}]")
    err.attempts = log
    raise err from None
