"""Attitude kinematics used by the sensor models and the estimators.

R = Rz(psi) Ry(theta) Rx(phi) maps body to world, (1.5); the body angular
velocity Omega = W(Phi) Phi_dot, (1.6). Plain-float versions (fast for one
vector) and vectorised numpy versions (for particle sets) are both here.
"""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(a: float) -> float:
    """``a`` wrapped into [-pi, pi) [rad]."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """R (3x3) of (1.5), body to world."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cp * ct, cp * st * sf - sp * cf, sp * sf + cp * st * cf],
            [sp * ct, cp * cf + sp * st * sf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


def rotation_columns(phi: float, theta: float, psi: float):
    """The three columns of R of (1.5) as tuples of plain floats (the
    entries of `rotation_matrix`, computed alike)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return ((cp * ct, sp * ct, -st),
            (cp * st * sf - sp * cf, cp * cf + sp * st * sf, ct * sf),
            (sp * sf + cp * st * cf, sp * st * cf - cp * sf, ct * cf))


def euler_rates_to_body_rates(phi, theta, dphi, dtheta, dpsi):
    """Omega = [p q r] from Euler rates, (1.6). Plain floats."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return (
        dphi - st * dpsi,
        cf * dtheta + ct * sf * dpsi,
        -sf * dtheta + ct * cf * dpsi,
    )


def body_rates_to_euler_rates(phi, theta, p, q, r):
    """Inverse of (1.6): Euler rates from body rates (|theta| < 90 deg)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    return (
        p + sf * tt * q + cf * tt * r,
        cf * q - sf * r,
        (sf * q + cf * r) / ct,
    )


def world_to_body_batch(rpy: np.ndarray, v_W: np.ndarray) -> np.ndarray:
    """R^T v for rows of ``rpy`` (N,3) and ``v_W`` (N,3); returns (N,3)."""
    phi, theta, psi = rpy[:, 0], rpy[:, 1], rpy[:, 2]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    vx, vy, vz = v_W[:, 0], v_W[:, 1], v_W[:, 2]
    bx = cp * ct * vx + sp * ct * vy - st * vz
    by = (
        (cp * st * sf - sp * cf) * vx
        + (cp * cf + sp * st * sf) * vy
        + ct * sf * vz
    )
    bz = (
        (sp * sf + cp * st * cf) * vx
        + (sp * st * cf - cp * sf) * vy
        + ct * cf * vz
    )
    return np.stack([bx, by, bz], axis=1)
