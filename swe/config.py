"""Settings of the analytical shallow-water solutions; the `[swe]` table of a scene file."""
from dataclasses import dataclass, field


@dataclass(frozen=True)
class SWESettings:
    dx: float = field(default=0.0, metadata={"unit": "m", "doc": "profile sampling interval; 0 = tank length / 2000",
                                             "ge": 0.0})

    def sampling(self, length: float) -> float:
        """The profile sampling interval: dx, or length / 2000 when dx is 0."""
        return self.dx or length / 2000
