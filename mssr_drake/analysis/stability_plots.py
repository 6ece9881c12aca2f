"""The stability analysis's figures (PNG)."""

from pathlib import Path

import numpy as np

from mssr_drake.plotting import plt
from mssr_drake.results import save_figure
from mssr_drake.scenario import LyapunovControllerParams
from mssr_drake.systems.navigation.lyapunov_math import lyapunov_command, lyapunov_derivative


def plot_lyapunov_trajectories(corrected: dict, printed: dict, path: Path) -> Path:
    """V(t)/V(0) along sample trajectories, for the corrected and the printed law."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for ax, study, title in [(axes[0], corrected, "eq. 20 without /ρ (used)"),
                             (axes[1], printed, "eq. 20 as printed (with /ρ)")]:
        V = study["V_recorded"]
        for row in V:
            ax.semilogy(study["t"], np.maximum(row / row[0], 1e-12), lw=0.8)
        s = study["summary"]
        ax.set_title(f"{title}\nconverged {100 * s['fraction_converged']:.1f}% of "
                     f"{s['initial_conditions']}, max V rise {s['max_lyapunov_increase']:.2g}")
        ax.set_xlabel("t [s]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("V(t) / V(0)")
    return save_figure(fig, path)


def plot_convergence_map(study: dict, path: Path) -> Path:
    """Time to the goal over (α₀, φ₀), one panel per ρ₀ (white: did not converge)."""
    rho_axis, angles = study["axes"]
    n_rho, n_angle = rho_axis.size, angles.size
    time = study["time_to_goal"].reshape(n_rho, n_angle, n_angle)
    converged = study["converged"].reshape(n_rho, n_angle, n_angle)
    panels = sorted(set([0, n_rho // 3, (2 * n_rho) // 3, n_rho - 1]))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4), squeeze=False,
                             sharey=True)
    vmax = np.nanmax(time)
    step = angles[1] - angles[0]
    extent = np.degrees([angles[0] - step / 2, angles[-1] + step / 2] * 2)
    for ax, i in zip(axes[0], panels):
        image = np.where(converged[i], time[i], np.nan)
        im = ax.imshow(image.T, origin="lower", extent=extent, vmin=0, vmax=vmax, cmap="viridis",
                       aspect="auto")
        ax.set_title(f"ρ₀ = {rho_axis[i]:.2g} m")
        ax.set_xlabel("α₀ [deg]")
    axes[0][0].set_ylabel("φ₀ [deg]")
    fig.colorbar(im, ax=axes[0].tolist(), label="time to goal [s]")
    s = study["summary"]
    fig.suptitle(f"Convergence map: {100 * s['fraction_converged']:.1f}% of "
                 f"{s['initial_conditions']} initial conditions reach the goal")
    return save_figure(fig, path)


def plot_ultimate_bound(noise: dict, path: Path) -> Path:
    """The ultimate bound of the true pose error against the noise bound ε̄."""
    eps = np.asarray(noise["noise_bounds"])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for variant, label, color in [("scenario_tolerance", "scenario's goal tolerance", "C0"),
                                  ("tolerance_matched_to_noise", "tolerance 2ε̄", "C1")]:
        series = noise[variant]
        ax1.plot(eps, series["ultimate_position_bound_m"], "o-", color=color, label=f"{label}: max")
        ax1.plot(eps, series["p95_position_error_m"], "s--", color=color, alpha=0.6,
                 label=f"{label}: 95th pct.")
        ax2.plot(eps, series["ultimate_heading_bound_deg"], "o-", color=color,
                 label=f"{label}: max")
        ax2.plot(eps, series["p95_heading_error_deg"], "s--", color=color, alpha=0.6,
                 label=f"{label}: 95th pct.")
    ax1.plot(eps, eps, "k:", lw=1, label="ε̄ itself")
    ax2.plot(eps, np.degrees(eps), "k:", lw=1, label="ε̄ itself")
    ax1.set_xlabel("noise bound ε̄ [m]")
    ax1.set_ylabel("true position error after settling [m]")
    ax2.set_xlabel("noise bound ε̄ [rad]")
    ax2.set_ylabel("true heading error after settling [deg]")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Bounded pose-measurement noise (eq. 21–22): {noise['runs_per_bound']} runs "
                 f"per ε̄, errors after {noise['settled_after_s']:g} s")
    return save_figure(fig, path)


def plot_printed_law_vdot(gains: LyapunovControllerParams, path: Path, *, rho: float = 0.1) -> Path:
    """The sign of V̇ over (α, φ) at one ρ: the corrected law against the printed one."""
    angles = np.linspace(-np.pi, np.pi, 241)
    A, P = np.meshgrid(angles, angles, indexing="ij")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    g = dict(k_v=gains.k_v, k_alpha=gains.k_alpha, h=gains.h)
    for ax, law in zip(axes, ["corrected", "as_printed"]):
        v, omega = lyapunov_command(rho, A, P, law=law, **g)
        vdot = lyapunov_derivative(rho, A, P, v, omega, h=gains.h)
        ax.contourf(np.degrees(A), np.degrees(P), vdot > 0, levels=[-0.5, 0.5, 1.5],
                    colors=["#cfe8cf", "#e8a0a0"])
        ax.set_title(f"{law}: V̇ > 0 on {100 * np.mean(vdot > 0):.1f}% (red), ρ = {rho:g} m")
        ax.set_xlabel("α [deg]")
        ax.set_ylabel("φ [deg]")
    return save_figure(fig, path)
