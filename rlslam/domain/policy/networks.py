"""The paper's Q-networks (§5.2): DQN's 2 × FC512 → 4 and DRQN's LSTM → FC512 → 4.

Both take the flat observation s_t^e of `rlslam.domain.state` (the window's states
concatenated, oldest first, shape (B, w · d)) and return one Q-value per action
(B, 4). The DRQN reshapes it to (B, w, d) and reads the LSTM's last output, so the
sequence is the window itself: it starts at the window's oldest state with a zero
hidden state, never inside a previous episode (the window is filled with the
episode's first state at a reset).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional

from rlslam.domain.state import ACTIONS


class QNetwork(nn.Module):
    """DQN / DDQN: observation → FC → ReLU → FC → ReLU → Q (4).

    Args:
        observation_size: w · d.
        hidden: width of both hidden layers.
    """

    def __init__(self, observation_size: int, hidden: int = 512) -> None:
        super().__init__()
        first, second = nn.Linear(observation_size, hidden), nn.Linear(hidden, hidden)
        out = nn.Linear(hidden, ACTIONS)
        self.layers = nn.Sequential(first, nn.ReLU(), second, nn.ReLU(), out)
        self._linears = (first, second, out)  # the same modules, typed, for `forward`

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Q-values (B, 4) of observations (B, w · d).

        The layers' own operations (linear, relu) on their parameters, without calling
        the five modules: the same numbers and gradients as `self.layers(observations)`,
        at about half the time of a one-row forward (an actor's step), which the
        modules' calls dominated."""
        first, second, out = self._linears
        h = functional.relu(functional.linear(observations, first.weight, first.bias))
        h = functional.relu(functional.linear(h, second.weight, second.bias))
        return functional.linear(h, out.weight, out.bias)


class RecurrentQNetwork(nn.Module):
    """DRQN: the window's states through an LSTM, its last output → FC → ReLU → Q (4).

    Args:
        observation_size: w · d.
        window: w, the sequence length.
        hidden: width of the fully connected layer.
        lstm_hidden: width of the LSTM.
    """

    def __init__(
        self, observation_size: int, window: int, hidden: int = 512, lstm_hidden: int = 256
    ) -> None:
        super().__init__()
        if observation_size % window:
            raise ValueError(f"observation size {observation_size} is not a multiple of {window}")
        self.window = window
        self.lstm = nn.LSTM(observation_size // window, lstm_hidden, batch_first=True)
        self.head = nn.Sequential(
            nn.Linear(lstm_hidden, hidden), nn.ReLU(), nn.Linear(hidden, ACTIONS)
        )

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """Q-values (B, 4) of observations (B, w · d)."""
        sequence = observations.reshape(observations.shape[0], self.window, -1)
        outputs, _ = self.lstm(sequence)
        return self.head(outputs[:, -1])


def build_network(
    observation_size: int, *, recurrent: bool, window: int, hidden: int, lstm_hidden: int, seed: int
) -> nn.Module:
    """A freshly initialised Q-network; `seed` fixes its weights (torch's global RNG
    is left as it was)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        if recurrent:
            return RecurrentQNetwork(observation_size, window, hidden, lstm_hidden)
        return QNetwork(observation_size, hidden)
