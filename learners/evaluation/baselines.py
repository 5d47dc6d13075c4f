"""Hand-written policies to calibrate learned ones against.

- ``random``: uniform moves.
- ``greedy``: memoryless; walks to the goal through the visible free tiles when the
  goal is in view, otherwise moves at random.
- ``frontier``: the same view plus a memory of every cell it has seen (placed with
  its own odometry, ``info["cell"]``); heads for the goal once seen, otherwise into
  the nearest unseen cell through the free cells it knows. A move into an unseen cell
  that left it in place marks that cell blocked (a bump is all a robot with a 1×1 view
  learns of a wall, or of a robot there); with a view of 3 or more the cells around
  it are always seen, so this never happens. A robot whose observation carries a told
  ``goal`` cell (``NavConfig.goal_known_by``) heads for that cell from the start, on a
  shortest path through the cells it knows to be free and the cells it has not seen
  (taken as free), replanned every step as walls come into view; a robot told nothing
  behaves as above. It reads only what the env gives it, so a robot outside
  ``goal_seen_by`` and not told the goal finds it only by stepping on it: with the
  goal hidden from a listener, ``frontier`` is the team without a channel.
- ``oracle_message``: ``frontier`` in which every robot is told the goal's cell (read
  off the layout at reset): what a listener can make of a perfect speaker's message
  with its own view, the ceiling of what a channel can carry for the goal.
- ``oracle``: BFS on the full map (the upper bound; it reads the true layout).

All of them send all-zero messages and draw from an explicit generator. Two robots
that want the same cell both stay (the rules), so deterministic planners would block
each other forever; after a collision the planning baselines back off with a random
move with probability ``backoff`` (0.5), as random backoff breaks ties in
decentralized protocols.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from mjnav.envs.random_policy import random_move
from mjnav.envs.spaces import NO_GOAL
from mjnav.world.maze import MOVES, N_MOVES, Cell, Layout, distance_map
from mjnav.world.tiles import Tile

UNKNOWN = -1


class BaselinePolicy:
    """Base: one move per agent from ``choose``; zero messages."""

    name = "baseline"
    backoff = 0.5

    def __init__(self, agents: list[str], comm_bits: int, rng: np.random.Generator):
        self.agents = agents
        self.comm_bits = comm_bits
        self.rng = rng

    def reset(self, layout: Layout, infos: dict[str, dict[str, Any]]) -> None:
        """Start of an episode; ``layout`` is only for policies that may read the true map."""

    def act(
        self, observations: dict[str, dict[str, np.ndarray]], infos: dict[str, dict[str, Any]]
    ) -> dict[str, dict[str, Any]]:
        actions = {}
        for i, agent in enumerate(self.agents):
            move = self.choose(i, observations[agent], infos[agent])
            if infos[agent].get("collisions", 0) and self.rng.random() < self.backoff:
                move = random_move(self.rng)
            action: dict[str, Any] = {"move": move}
            if self.comm_bits:
                action["message"] = np.zeros(self.comm_bits, dtype=np.uint8)
            actions[agent] = action
        return actions

    def choose(self, i: int, obs: dict[str, np.ndarray], info: dict[str, Any]) -> int:
        raise NotImplementedError


class RandomPolicy(BaselinePolicy):
    name = "random"
    backoff = 0.0

    def choose(self, i: int, obs: dict[str, np.ndarray], info: dict[str, Any]) -> int:
        return random_move(self.rng)


class GreedyViewPolicy(BaselinePolicy):
    name = "greedy"

    def choose(self, i: int, obs: dict[str, np.ndarray], info: dict[str, Any]) -> int:
        tiles = obs["tiles"]
        half = tiles.shape[0] // 2
        goal = np.argwhere(tiles == Tile.GOAL)
        if len(goal):
            passable = (tiles == Tile.FLOOR) | (tiles == Tile.GOAL) | (tiles == Tile.AGENT)
            move = first_move(passable, (half, half), lambda c: tiles[c] == Tile.GOAL, self.rng)
            if move is not None:
                return move
        return random_move(self.rng)


class FrontierPolicy(BaselinePolicy):
    name = "frontier"

    def reset(self, layout: Layout, infos: dict[str, dict[str, Any]]) -> None:
        # Only the size of the memory comes from the layout; its contents come from the view.
        self.memory = [np.full(layout.shape, UNKNOWN, dtype=np.int8) for _ in self.agents]
        self.tried: list[tuple[Cell, Cell] | None] = [None] * len(self.agents)

    def act(
        self, observations: dict[str, dict[str, np.ndarray]], infos: dict[str, dict[str, Any]]
    ) -> dict[str, dict[str, Any]]:
        actions = super().act(observations, infos)
        for i, agent in enumerate(self.agents):  # the move taken, backoff included
            (r, c), (dr, dc) = infos[agent]["cell"], MOVES[actions[agent]["move"]]
            self.tried[i] = ((r, c), (r + dr, c + dc))
        return actions

    def choose(self, i: int, obs: dict[str, np.ndarray], info: dict[str, Any]) -> int:
        memory = self.memory[i]
        cell = tuple(info["cell"])
        self._remember(memory, obs["tiles"], cell)
        tried = self.tried[i]
        if (
            tried is not None
            and tried[0] == cell  # the last move left it in place
            and _inside(memory, tried[1])
            and memory[tried[1]] == UNKNOWN  # into a cell it could not see
        ):
            memory[tried[1]] = Tile.WALL
        passable = (memory == Tile.FLOOR) | (memory == Tile.GOAL)
        passable[cell] = True
        told = self.told_goal(obs)
        if told is not None and told != cell:
            move = self._towards(memory, passable, cell, told)
            if move is not None:
                return move
        if (memory == Tile.GOAL).any():
            target = lambda c: memory[c] == Tile.GOAL  # noqa: E731
        else:
            # Unseen cells are targets, entered from a known free cell: first_move
            # returns at the first target it reaches, so no path runs through one.
            passable |= memory == UNKNOWN
            target = lambda c: memory[c] == UNKNOWN  # noqa: E731
        move = first_move(passable, cell, target, self.rng)
        return random_move(self.rng) if move is None else move

    def told_goal(self, obs: dict[str, np.ndarray]) -> Cell | None:
        """The goal's cell the robot was told (its ``goal`` entry), or None."""
        goal = obs.get("goal")
        if goal is None or (np.asarray(goal) == NO_GOAL).any():
            return None
        return int(goal[0]), int(goal[1])

    def _towards(
        self, memory: np.ndarray, passable: np.ndarray, cell: Cell, goal: Cell
    ) -> int | None:
        """First move to ``goal`` through known free and unseen cells; None if walled off."""
        if not _inside(memory, goal):
            raise ValueError(f"told goal {goal} is outside the {memory.shape} maze")
        open_cells = passable | (memory == UNKNOWN)
        open_cells[goal] = True  # a robot waiting there reads as floor in memory
        return first_move(open_cells, cell, lambda c: c == goal, self.rng)

    @staticmethod
    def _remember(memory: np.ndarray, tiles: np.ndarray, cell: Cell) -> None:
        view = tiles.shape[0]
        half = view // 2
        h, w = memory.shape
        r0, c0 = cell[0] - half, cell[1] - half
        rs, cs = max(r0, 0), max(c0, 0)
        re, ce = min(r0 + view, h), min(c0 + view, w)
        seen = tiles[rs - r0 : re - r0, cs - c0 : ce - c0].copy()
        # Robots move on: remember the floor under them (the goal is shown over robots).
        seen[(seen == Tile.AGENT) | (seen == Tile.SELF)] = Tile.FLOOR
        memory[rs:re, cs:ce] = seen


class OracleMessagePolicy(FrontierPolicy):
    """``frontier`` with every robot told the goal's cell, whatever its observation says."""

    name = "oracle_message"

    def reset(self, layout: Layout, infos: dict[str, dict[str, Any]]) -> None:
        super().reset(layout, infos)
        self.goal: Cell = layout.goal

    def told_goal(self, obs: dict[str, np.ndarray]) -> Cell | None:
        return self.goal


class OraclePolicy(BaselinePolicy):
    name = "oracle"

    def reset(self, layout: Layout, infos: dict[str, dict[str, Any]]) -> None:
        self.dist = distance_map(layout.walls, layout.goal)
        self.shape = layout.shape

    def act(self, observations, infos):  # type: ignore[override]
        self._occupied = {infos[a]["cell"] for a in self.agents}
        return super().act(observations, infos)

    def choose(self, i: int, obs: dict[str, np.ndarray], info: dict[str, Any]) -> int:
        r, c = info["cell"]
        here = self.dist[r, c]
        best, fallback = [], []
        for m, (dr, dc) in enumerate(MOVES):
            d = self.dist[r + dr, c + dc]
            if 0 <= d < here:
                (fallback if (r + dr, c + dc) in self._occupied and d > 0 else best).append(m)
        options = best or fallback or [random_move(self.rng)]
        return int(options[int(self.rng.integers(len(options)))])


def _inside(grid: np.ndarray, cell: Cell) -> bool:
    return 0 <= cell[0] < grid.shape[0] and 0 <= cell[1] < grid.shape[1]


def first_move(
    passable: np.ndarray,
    start: Cell,
    is_target: Callable[[Cell], bool],
    rng: np.random.Generator,
) -> int | None:
    """First move of a shortest 4-connected path from ``start`` to a target cell.

    BFS over ``passable`` cells with the neighbour order shuffled by ``rng`` (so ties
    break at random); None when no target is reachable or ``start`` is one.
    """
    h, w = passable.shape
    order = rng.permutation(N_MOVES)
    first: dict[Cell, int] = {start: -1}
    frontier = deque([start])
    while frontier:
        cell = frontier.popleft()
        if cell != start and is_target(cell):
            return first[cell]
        for m in order:
            dr, dc = MOVES[m]
            nxt = (cell[0] + dr, cell[1] + dc)
            if 0 <= nxt[0] < h and 0 <= nxt[1] < w and passable[nxt] and nxt not in first:
                first[nxt] = int(m) if cell == start else first[cell]
                frontier.append(nxt)
    return None


BASELINES: dict[str, type[BaselinePolicy]] = {
    cls.name: cls
    for cls in (RandomPolicy, GreedyViewPolicy, FrontierPolicy, OracleMessagePolicy, OraclePolicy)
}


def make_baseline(
    name: str, agents: list[str], comm_bits: int, rng: np.random.Generator
) -> BaselinePolicy:
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; expected one of {sorted(BASELINES)}")
    return BASELINES[name](agents, comm_bits, rng)
