"""Reference co-simulation of a Plant, written independently of the LFT assembly.

At every sample the algebraic equations y_i = C_i x_i + D_i u_i and
u = sum(gain * source) are solved together as one dense linear system built
from the signal names (patterns matched with fnmatch here, not with the
package's resolver); then every submodel advances its own state.
"""

from __future__ import annotations

import fnmatch

import numpy as np


def _expand(terms, sources):
    out = {}
    for term in terms:
        if any(ch in term.source for ch in "*?["):
            names = fnmatch.filter(sources, term.source)
        else:
            names = [term.source] if term.source in sources else []
        for name in names:
            out[name] = out.get(name, 0.0) + term.gain
    return out


class CoSimulation:
    """Algebraic part of the interconnection, solved by names."""

    def __init__(self, plant):
        self.units = [u for u in plant.submodels.values() if u.active]
        self.w = list(plant.inputs)
        self.z = list(plant.outputs)
        self.sources = self.w + [f"{u.name}.{o}" for u in self.units for o in u.outputs]
        unknowns = [f"{u.name}.{s}" for u in self.units for s in u.inputs] + [
            f"{u.name}.{o}" for u in self.units for o in u.outputs
        ]
        self.index = {name: k for k, name in enumerate(unknowns)}
        n = len(unknowns)
        self.M = np.eye(n)
        self.Mw = np.zeros((n, len(self.w)))
        conns = plant.connections
        for u in self.units:
            for s in u.inputs:
                row = self.index[f"{u.name}.{s}"]
                for src, gain in _expand(conns.get(f"{u.name}.{s}", ()), self.sources).items():
                    if src in self.w:
                        self.Mw[row, self.w.index(src)] += gain
                    else:
                        self.M[row, self.index[src]] -= gain
            for k, o in enumerate(u.outputs):
                row = self.index[f"{u.name}.{o}"]
                for j, s in enumerate(u.inputs):
                    self.M[row, self.index[f"{u.name}.{s}"]] -= u.model.D[k, j]
        self.z_terms = [_expand(plant.outputs[name], self.sources) for name in self.z]

    def signals(self, states, w):
        """All submodel inputs/outputs given each unit's state and the external inputs."""
        rhs = self.Mw @ w
        for u, x in zip(self.units, states):
            for k, o in enumerate(u.outputs):
                rhs[self.index[f"{u.name}.{o}"]] += (np.asarray(u.model.C) @ x)[k] if u.model.n_states else 0.0
        return np.linalg.solve(self.M, rhs)

    def inputs_of(self, sig, u):
        return np.array([sig[self.index[f"{u.name}.{s}"]] for s in u.inputs])

    def outputs(self, sig, w):
        value = {name: w[k] for k, name in enumerate(self.w)}
        value.update({f"{u.name}.{o}": sig[self.index[f"{u.name}.{o}"]] for u in self.units for o in u.outputs})
        return np.array([sum(g * value[s] for s, g in terms.items()) for terms in self.z_terms])

    def derivative(self, states, w):
        """Continuous time: dx_i/dt for every unit, and z."""
        sig = self.signals(states, w)
        dx = [np.asarray(u.model.A) @ x + np.asarray(u.model.B) @ self.inputs_of(sig, u) for u, x in zip(self.units, states)]
        return dx, self.outputs(sig, w)


def cosimulate(plant, w, x0=None):
    """Discrete-time co-simulation; returns z (N, n_z) and the state trajectory (N, n_x)."""
    cs = CoSimulation(plant)
    states = []
    pos = 0
    for u in cs.units:
        n = u.model.n_states
        states.append(np.zeros(n) if x0 is None else np.asarray(x0[pos : pos + n], dtype=float))
        pos += n
    z_out, x_out = [], []
    for wk in np.atleast_2d(w):
        x_out.append(np.concatenate(states) if states else np.zeros(0))
        sig = cs.signals(states, wk)
        z_out.append(cs.outputs(sig, wk))
        states = [np.asarray(u.model.A) @ x + np.asarray(u.model.B) @ cs.inputs_of(sig, u) for u, x in zip(cs.units, states)]
    return np.array(z_out), np.array(x_out)
