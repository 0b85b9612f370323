"""Why a run failed: the cause of its first terminal event (a flip or a non-finite state), and
the phase and the time at which it happened, read from the trace's latched health flags.

A run fails once: the state freezes at the first flip or non-finite step (``sim.make_rollout``),
so the trace sample at which ``flipped | nonfinite`` first reads true is the failure. Its cause,
the first of these that holds there:

- ``nonfinite``: the state went non-finite (or a joint's speed diverged);
- ``stroke_end``: the plate had reached its stroke end (within ``STROKE_END_M`` of
  ``Params.l_max``) by then: eq. (5) displaced the CoM as far as the plate goes, past what the
  tip's friction held (the tip then slips, or the vehicle pitches over);
- ``slip``: the tip had slid along the wall (``slipped``: more than the health slide threshold in
  the task's scored phase) before the vehicle went over;
- ``contact_loss``: the tip had lost the wall (``contact_lost``) before it went over;
- ``unstable``: none of these: the attitude loop itself lost the vehicle, in free flight or
  against the wall (``fail_phase`` says which).

The time resolution is the trace's sample period (0.1 s at a sweep's 10 Hz).
"""

from __future__ import annotations

import jax.numpy as jp

#: The causes, by code (``fail_cause``); 0: the run did not fail.
CAUSES = ("none", "nonfinite", "stroke_end", "slip", "contact_loss", "unstable")
#: m, how close to ``Params.l_max`` the plate counts as at its stroke end
STROKE_END_M = 0.001
#: the trace fields ``failure`` reads
FIELDS = ("t", "phase", "l", "flipped", "nonfinite", "slipped", "contact_lost")


def failure(trace, l_max) -> dict:
    """``fail_cause`` (int32 code of ``CAUSES``), ``fail_phase`` (int32, -1 if the run did not
    fail) and ``fail_time_s`` (s, NaN if it did not) of one trace; jittable and vmappable."""
    done = trace["flipped"] | trace["nonfinite"]
    failed = done.any()
    i = jp.argmax(done)  # the first sample of the failure (0 if none: masked below)
    at = lambda name: trace[name][i]  # noqa: E731
    reached = jp.max(jp.where(jp.arange(done.shape[0]) <= i, trace["l"], -jp.inf))  # the plate's furthest so far
    conds = (at("nonfinite"), reached >= l_max - STROKE_END_M, at("slipped"), at("contact_lost"))
    code = jp.asarray(len(CAUSES) - 1, jp.int32)  # unstable, unless an earlier cause holds
    for c, cond in reversed(list(enumerate(conds, start=1))):
        code = jp.where(cond, jp.int32(c), code)
    return {"fail_cause": jp.where(failed, code, jp.int32(0)),
            "fail_phase": jp.where(failed, trace["phase"][i].astype(jp.int32), jp.int32(-1)),
            "fail_time_s": jp.where(failed, trace["t"][i], jp.nan)}


def names(codes) -> list:
    """The cause names of an array of ``fail_cause`` codes."""
    return [CAUSES[int(c)] for c in codes]
