"""Network configurations (torch-free, so run-time code can read them)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

ARCHS = ("renet", "hourglass", "effnet-lite0")


@dataclass(frozen=True)
class NetConfig:
    """``width``: channel multiplier on paper Table 1; ``N``: input size (heatmaps are N x N too)."""

    name: str
    width: float
    N: int
    dropout: float = 0.2

    def channels(self, c: int) -> int:
        return max(4, int(round(c * self.width)))

    def to_dict(self) -> dict:
        return asdict(self)


CONFIGS = {
    "paper": NetConfig("paper", 1.0, 256),
    "lite": NetConfig("lite", 0.25, 128),
    "tiny": NetConfig("tiny", 0.0625, 64),  # for tests only
}
