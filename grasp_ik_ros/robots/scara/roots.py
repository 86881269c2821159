"""One-dimensional numerics: a minimum (Brent) and roots of bracketed sign changes (regula falsi)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def brent_min(f, a: float, b: float, x: float, fx: float, xtol: float = 1e-13, iters: int = 100) -> float:
    """Minimum of f in [a, b] starting from an interior x with f(x) = fx (Brent: parabolic steps, golden guard)."""
    golden = 0.3819660112501051
    w = v = x
    fw = fv = fx
    d = e = 0.0
    for _ in range(iters):
        m = 0.5 * (a + b)
        tol1 = xtol + 1e-12 * abs(x)
        if abs(x - m) <= 2.0 * tol1 - 0.5 * (b - a):
            break
        use_golden = True
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0:
                p = -p
            q = abs(q)
            if abs(p) < abs(0.5 * q * e) and a * q < (x * q + p) and (x * q + p) < b * q:
                e, d = d, p / q
                u = x + d
                if u - a < 2 * tol1 or b - u < 2 * tol1:
                    d = tol1 if x < m else -tol1
                use_golden = False
        if use_golden:
            e = (b - x) if x < m else (a - x)
            d = golden * e
        u = x + (d if abs(d) >= tol1 else (tol1 if d > 0 else -tol1))
        fu = f(u)
        if fu <= fx:
            if u < x:
                b = x
            else:
                a = x
            v, fv, w, fw, x, fx = w, fw, x, fx, u, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, fv, w, fw = w, fw, u, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
    return x


def regula_falsi(f: Callable[[float], float], x0: float, x1: float, f0: float, f1: float, iters: int = 100) -> float:
    """Root of f in [x0, x1] (f0, f1 of opposite signs).

    Regula falsi (Illinois), with a bisection step whenever the bracket did not halve over the
    last two steps; stops where f is within 1e-15 of zero, the bracket is a few ulps wide, or f
    leaves its domain (not finite: the better end so far is returned).
    """
    xa, fa, xb, fb = float(x0), float(f0), float(x1), float(f1)
    prev = [2.0 * abs(xb - xa)] * 2
    for _ in range(iters):
        w = abs(xb - xa)
        if w <= 4e-16 * max(1.0, abs(xa), abs(xb)):
            break
        if w > 0.5 * prev[0]:
            x = 0.5 * (xa + xb)
        else:
            x = xb - fb * (xb - xa) / (fb - fa)
            if not (min(xa, xb) < x < max(xa, xb)):
                x = 0.5 * (xa + xb)
        prev = [prev[1], w]
        fx = f(x)
        if not math.isfinite(fx):
            break
        if abs(fx) <= 1e-15:
            return x
        if fx * fb < 0:
            xa, fa = xb, fb
        else:
            fa *= 0.5
        xb, fb = x, fx
    return xb if abs(fb) <= abs(fa) else xa


def regula_falsi_batch(f: Callable[[np.ndarray, np.ndarray], np.ndarray], xa: np.ndarray, xb: np.ndarray,
                       fa: np.ndarray, fb: np.ndarray, iters: int = 100) -> np.ndarray:
    """Roots of several bracketed sign changes at once (regula falsi, Illinois, with a bisection guard).

    Args:
        f: ``(x (k,), active (k,)) -> (k,)`` values of the functions ``active`` (indices of the
            brackets) at ``x``.
        xa: (K,) one end of each bracket (overwritten).
        xb: (K,) the other end (overwritten).
        fa: (K,) the function values at ``xa``, of the opposite sign to ``fb`` (overwritten).
        fb: (K,) the function values at ``xb`` (overwritten).
        iters: most steps.

    Returns:
        (K,) the better end of each final bracket (a bracket whose function left its domain
        keeps the better end reached).
    """
    prev = [2.0 * np.abs(xb - xa)] * 2
    done = np.zeros(len(xa), dtype=bool)
    for _ in range(iters):
        w = np.abs(xb - xa)
        done |= w <= 4e-16 * np.maximum(1.0, np.maximum(np.abs(xa), np.abs(xb)))
        act = np.nonzero(~done)[0]
        if not len(act):
            break
        with np.errstate(divide='ignore', invalid='ignore'):
            x = xb - fb * (xb - xa) / (fb - fa)
        inside = (x > np.minimum(xa, xb)) & (x < np.maximum(xa, xb)) & (w <= 0.5 * prev[0])
        x = np.where(inside, x, 0.5 * (xa + xb))
        prev = [prev[1], w]
        fx = f(x[act], act)
        for k, s_ in enumerate(act):
            fk = fx[k]
            if not np.isfinite(fk):
                done[s_] = True  # left the domain of the function: keep the bracket's best end
                continue
            if fk == 0.0:
                xb[s_], fb[s_] = x[s_], 0.0
                done[s_] = True
                continue
            if fk * fb[s_] < 0:
                xa[s_], fa[s_] = xb[s_], fb[s_]
            else:
                fa[s_] *= 0.5
            xb[s_], fb[s_] = x[s_], fk
    return np.where(np.abs(fb) <= np.abs(fa), xb, xa)
