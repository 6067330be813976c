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


def cosimulate_with_delays(plant, w):
    """Discrete-time co-simulation of units with input and output dead times, by history buffers.

    Written apart from the shift-register absorption of the package: at sample t a unit sees its
    input j as it was ``input_delay[j]`` samples ago and shows its output k as its undelayed value
    ``output_delay[k]`` samples ago; only channels without dead time enter the algebraic equations
    of sample t. Returns z (N, n_z).
    """
    cs = CoSimulation(plant)
    n_sig = len(cs.index)
    base = cs.M.copy()
    for u in cs.units:  # drop the feedthrough terms of CoSimulation; they are re-entered below per delay
        for k, o in enumerate(u.outputs):
            for j, s in enumerate(u.inputs):
                base[cs.index[f"{u.name}.{o}"], cs.index[f"{u.name}.{s}"]] += u.model.D[k, j]
    M = base.copy()
    for u in cs.units:
        d_in, d_out = u.model.input_delay, u.model.output_delay
        for k, o in enumerate(u.outputs):
            if d_out[k] == 0:
                for j, s in enumerate(u.inputs):
                    if d_in[j] == 0:
                        M[cs.index[f"{u.name}.{o}"], cs.index[f"{u.name}.{s}"]] -= u.model.D[k, j]
    states = {u.name: np.zeros(u.model.n_states) for u in cs.units}
    past_u = {u.name: [] for u in cs.units}      # unit inputs u(0..t-1)
    past_yhat = {u.name: [] for u in cs.units}   # undelayed outputs yhat(0..t-1)

    def ago(history, lag, size):
        return history[-lag] if lag <= len(history) else np.zeros(size)

    z_out = []
    for wk in np.atleast_2d(w):
        rhs = cs.Mw @ wk
        for u in cs.units:
            model, x = u.model, states[u.name]
            d_in, d_out = model.input_delay, model.output_delay
            Cx = np.asarray(model.C) @ x if model.n_states else np.zeros(model.n_outputs)
            for k, o in enumerate(u.outputs):
                row = cs.index[f"{u.name}.{o}"]
                if d_out[k] > 0:
                    rhs[row] = ago(past_yhat[u.name], d_out[k], model.n_outputs)[k]
                    continue
                rhs[row] += Cx[k]
                for j in range(model.n_inputs):
                    if d_in[j] > 0:
                        rhs[row] += model.D[k, j] * ago(past_u[u.name], d_in[j], model.n_inputs)[j]
        M_t = M.copy()
        for u in cs.units:  # a delayed output is known: its row is the identity
            for k, o in enumerate(u.outputs):
                if u.model.output_delay[k] > 0:
                    row = cs.index[f"{u.name}.{o}"]
                    M_t[row] = 0.0
                    M_t[row, row] = 1.0
        sig = np.linalg.solve(M_t, rhs) if n_sig else np.zeros(0)
        z_out.append(cs.outputs(sig, wk))
        for u in cs.units:
            model, x = u.model, states[u.name]
            now = cs.inputs_of(sig, u)
            seen = np.array([now[j] if model.input_delay[j] == 0 else ago(past_u[u.name], model.input_delay[j],
                                                                            model.n_inputs)[j]
                             for j in range(model.n_inputs)])
            Cx = np.asarray(model.C) @ x if model.n_states else np.zeros(model.n_outputs)
            past_yhat[u.name].append(Cx + model.D @ seen)
            past_u[u.name].append(now)
            if model.n_states:
                states[u.name] = np.asarray(model.A) @ x + np.asarray(model.B) @ seen
    return np.array(z_out)
