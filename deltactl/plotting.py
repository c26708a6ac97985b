"""Figures of a run (the paper's Figs. 3-5) and of a comparison, written to PNG files."""

import matplotlib

matplotlib.use("Agg")  # headless: every figure goes to a file

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_run", "plot_comparison"]

LABELS = {"ctc": "CTC + PD", "smc": "SMC", "nnsmc": "NN-SMC"}


def plot_run(res, path, title=None):
    """(a) platform path, desired vs actual, in 3-D; (b) tracking errors; (c) torques."""
    fig = plt.figure(figsize=(13, 8.5), layout="constrained")
    gs = fig.add_gridspec(3, 2, width_ratios=[1.25, 1.4])
    ax = fig.add_subplot(gs[:, 0], projection="3d")
    ax.plot(*res.x_d.T, "k--", lw=1.2, label="desired")
    ax.plot(*res.x.T, "C3", lw=1.0, label="actual")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m, down)", labelpad=4)
    # Equal scales: a 1e-5 m wobble in z must not look like the circle's size.
    span = max(np.ptp(res.x_d[:, 0]), np.ptp(res.x_d[:, 1]), 1e-3)
    zc = float(np.mean(res.x_d[:, 2]))
    ax.set_zlim(zc + span / 2, zc - span / 2)  # z points down
    ax.legend(loc="upper left")
    ax.set_title("(a) platform path")

    e = res.theta - res.theta_d
    ax1 = fig.add_subplot(gs[0, 1])
    for i in range(3):
        ax1.plot(res.t, e[:, i], lw=0.9, label=f"$\\theta_{i + 1} - \\theta_{{d{i + 1}}}$")
    ax1.set_ylabel("joint error (rad)")
    ax1.set_title("(b) tracking errors")
    ax1.legend(ncol=3, fontsize=8)
    ax2 = fig.add_subplot(gs[1, 1], sharex=ax1)
    ex = res.x - res.x_d
    for i, c in enumerate("xyz"):
        ax2.plot(res.t, ex[:, i], lw=0.9, label=f"{c} - {c}$_d$")
    ax2.set_ylabel("platform error (m)")
    ax2.legend(ncol=3, fontsize=8)
    ax3 = fig.add_subplot(gs[2, 1], sharex=ax1)
    for i in range(3):
        ax3.plot(res.t, res.u[:, i], lw=0.7, label=f"$u_{i + 1}$")
    ax3.set_ylabel("torque (N m)")
    ax3.set_xlabel("t (s)")
    ax3.set_title("(c) control torques")
    ax3.legend(ncol=3, fontsize=8)
    fig.suptitle(title or f"{LABELS.get(res.options.get('controller'), '')} "
                 f"(mismatch {res.options.get('mismatch')}, disturbance {res.options.get('disturbance')})")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_comparison(results, path):
    """Joint-error norm, platform error and torques of several runs, overlaid."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True, layout="constrained")
    for name, res in results.items():
        lab = LABELS.get(name, name)
        # from the second sample on: every run starts exactly on the trajectory (error 0)
        axes[0].semilogy(res.t[1:], np.linalg.norm(res.theta - res.theta_d, axis=1)[1:], lw=0.9, label=lab)
        axes[1].semilogy(res.t[1:], np.linalg.norm(res.x - res.x_d, axis=1)[1:], lw=0.9, label=lab)
        axes[2].plot(res.t, res.u[:, 0], lw=0.6, label=f"{lab}, $u_1$")
    axes[0].set_ylabel("|θ − θ_d| (rad)")
    axes[1].set_ylabel("|x − x_d| (m)")
    axes[2].set_ylabel("torque u₁ (N m)")
    axes[2].set_xlabel("t (s)")
    for a in axes:
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    axes[0].set_title("Controller comparison")
    fig.savefig(path, dpi=110)
    plt.close(fig)
