"""Cell-grid neighbour search: counting sort by cell, with a scan that runs on every backend;
and the Verlet neighbour lists built with it (NeighbourLists, at the end).

For a search radius `support` (the solver's is 2h + skin) the cells are support/reach wide,
reach = 2, so a particle's neighbours lie in the 5^d cells around its own; cells of half the
radius waste a third fewer candidate pairs than cells of the whole radius (25 against 36
squared half-radii of searched area in 2D). Each build (Green 2008, "Particle simulation using CUDA"):

  1. count the particles in each cell (an integer atomic returns each particle's rank);
  2. exclusive scan of the counts -> first slot of each cell;
  3. scatter particle ids to their cell's slots;
  4. order each cell's ids by a stable key, so the summation order, and hence the result,
     does not depend on thread scheduling (bit-reproducible runs and resumes on cpu);
  5. the caller gathers particle attributes in that order (locality in the pair loop).

Cells are numbered along the axis with the fewest cells fastest and the one with the most
slowest (in the tanks here: height fastest, length slowest), so the cells of a row along the
fastest axis (c - reach .. c + reach) are contiguous: the neighbour loop visits
(2 reach + 1)^(d-1) slot ranges, not (2 reach + 1)^d cells. That order also keeps a particle's
neighbours within the fewest slots of it in the sorted order (the striped pair schedule of
fluid.FluidModel cuts the slots into stripes that wide: narrower stripes, more of them to
share between threads; 2D seed case: 321 slots, against 1,821 with the length fastest). Cells beyond the grid edge
are clamped into it (ghosts may lie up to 2h outside the tank); particles marked retired go
to one extra bucket after the last cell that no query visits.

taichi 1.7.4's PrefixSumExecutor runs only on CUDA and Vulkan, so the scan is written here:
blocks scanned in parallel, the block sums serially, then the block offsets added.
"""


import math

import numpy as np
import taichi as ti


@ti.func
def exclusive_scan(counts: ti.template(), starts: ti.template(), block_sums: ti.template(), n: int,
                   block: ti.template()):
    """starts[k] = sum(counts[:k]) for k in [0, n]; three top-level passes."""
    n_blocks = (n + block - 1) // block
    for b in range(n_blocks):
        total = 0
        for k in range(b * block, ti.min((b + 1) * block, n)):
            starts[k] = total
            total += counts[k]
        block_sums[b] = total
    ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
    for _ in range(1):  # one thread: the block sums are few
        running = 0
        for b in range(n_blocks):
            s = block_sums[b]
            block_sums[b] = running
            running += s
        starts[n] = running
    for k in range(n):
        starts[k] += block_sums[k // block]


@ti.data_oriented
class NeighbourGrid:
    """A uniform grid of cells `cell_size` wide over the box [lower, upper] (metres)."""

    def __init__(self, lower, upper, support: float, capacity: int, reach: int = 2):
        self.dim = len(lower)
        self.reach = reach  # cells searched on each side: cells are support / reach wide
        self.span = 2 * reach + 1
        self.n_rows = self.span ** (self.dim - 1)
        # The list build visits rows as `row_groups` run-time iterations of `rows_unrolled`
        # static ones: all 5 rows unrolled in 2D (a third faster), none in 3D, where unrolling
        # 25 rows of the search's body makes LLVM take minutes and gigabytes to compile.
        # Point queries (probes, renderer) loop over all rows at run time.
        self.rows_unrolled = self.span if self.dim == 2 else 1
        self.row_groups = self.n_rows // self.rows_unrolled
        cell_size = support / reach
        self.cell_size = float(cell_size)
        self.lower = tuple(float(v) for v in lower)
        self.shape = tuple(max(1, math.ceil((hi - lo) / cell_size)) for lo, hi in zip(lower, upper))
        self.axes = tuple(sorted(range(self.dim), key=lambda a: self.shape[a]))  # fastest first
        self.n_cells = math.prod(self.shape)
        self.retired_cell = self.n_cells  # the extra bucket
        n_buckets = self.n_cells + 1
        self.block = max(64, int(math.sqrt(n_buckets)))
        self.capacity = capacity

        self.cell_count = ti.field(ti.i32, n_buckets)
        self.cell_start = ti.field(ti.i32, n_buckets + 1)
        self.block_sums = ti.field(ti.i32, (n_buckets + self.block - 1) // self.block)
        self.particle_cell = ti.field(ti.i32, capacity)
        self.particle_rank = ti.field(ti.i32, capacity)
        self.sorted_id = ti.field(ti.i32, capacity)  # slot k of the sorted order holds particle sorted_id[k]

    def memory_bytes(self) -> int:
        return 4 * (2 * (self.n_cells + 2) + self.block_sums.shape[0] + 3 * self.capacity)

    @ti.func
    def cell_coord(self, x):
        c = ti.Vector.zero(ti.i32, self.dim)
        for a in ti.static(range(self.dim)):
            c[a] = ti.min(ti.max(ti.floor((x[a] - self.lower[a]) / self.cell_size, ti.i32), 0), self.shape[a] - 1)
        return c

    @ti.func
    def linear(self, c):
        index = c[self.axes[self.dim - 1]]
        for q in ti.static(range(self.dim - 2, -1, -1)):
            index = index * self.shape[self.axes[q]] + c[self.axes[q]]
        return index

    @ti.func
    def build(self, positions: ti.template(), tags: ti.template(), retired_tag: ti.template(),
              keys: ti.template(), n):
        """Sort particles [0, n) into cells; afterwards sorted_id lists them cell by cell.

        Particles whose tag is `retired_tag` are left out; `keys` orders particles inside a cell.
        """
        for c in range(self.n_cells + 1):
            self.cell_count[c] = 0
        for i in range(n):
            cell = self.retired_cell
            if tags[i] != retired_tag:
                cell = self.linear(self.cell_coord(positions[i]))
            self.particle_cell[i] = cell
            self.particle_rank[i] = ti.atomic_add(self.cell_count[cell], 1)
        exclusive_scan(self.cell_count, self.cell_start, self.block_sums, self.n_cells + 1, self.block)
        for i in range(n):
            self.sorted_id[self.cell_start[self.particle_cell[i]] + self.particle_rank[i]] = i
        for c in range(self.n_cells):  # insertion sort: cells hold ~(2h/dx)^d particles
            lo = self.cell_start[c]
            hi = self.cell_start[c + 1]
            for k in range(lo + 1, hi):
                item = self.sorted_id[k]
                item_key = keys[item]
                j = k - 1
                while j >= lo and keys[self.sorted_id[j]] > item_key:
                    self.sorted_id[j + 1] = self.sorted_id[j]
                    j -= 1
                self.sorted_id[j + 1] = item

    @ti.func
    def row_range(self, base, row):
        """Slot range [start, end) of one row of cells around cell `base`: the cells
        base + (-reach..reach along the fastest axis, offsets of `row` on the other axes).
        Empty outside the grid.

        `row` may be a run-time value; the list build unrolls it (group * rows_unrolled + r).
        (A single function returning all rows as a local matrix miscompiles on vulkan.)"""
        c = base
        inside = True
        for q in ti.static(range(1, self.dim)):
            a = ti.static(self.axes[q])
            c[a] = base[a] + (row // self.span ** (q - 1)) % self.span - self.reach
            if c[a] < 0 or c[a] >= self.shape[a]:
                inside = False
        start = 0
        end = 0
        if inside:
            first = c
            last = c
            fast = ti.static(self.axes[0])
            first[fast] = ti.max(base[fast] - self.reach, 0)
            last[fast] = ti.min(base[fast] + self.reach, self.shape[fast] - 1)
            start = self.cell_start[self.linear(first)]
            end = self.cell_start[self.linear(last) + 1]
        return ti.Vector([start, end])


@ti.data_oriented
class NeighbourLists:
    """Verlet neighbour lists (Verlet 1967; in SPH e.g. Dominguez et al. 2011): for every
    fluid slot of the sorted order, the slots within `radius` = 2h + skin, found once with the
    cell grid and kept while no pair can have closed the skin.

    A pair's distance changes by at most the sum of the two particles' displacements, so the
    lists stay complete while twice the largest displacement since the build is below the
    skin (the solver also counts the plate's, which moves the ghosts it mirrors). Between
    builds the pair loops read each particle's list and keep only the pairs within 2h: the
    wasted candidates drop from about half of the grid's cells to the skin's thin shell, and
    the grid, the sort and the ghost set are not redone each step.

    Storage: rows only for the listed (fluid) slots, numbered in sorted order (row_of[k], a
    scan of the tags at each build: ghost slots, half as many again as the fluid ones in 3D,
    get none), packed without padding in one pool (`table`) as a sliced ELLPACK (SELL-C):
    `slice` consecutive rows share a slice as wide as its longest row, entry m of the rows of
    a slice contiguous. The build searches twice: once to count each row, then (slice widths
    scanned into slice offsets) to fill it. On a CPU slice = 1: each row contiguous, no
    padding (one thread walks it); on a GPU (`column_major`) slice = 32, a warp's threads,
    which hold neighbouring particles, read neighbouring words. The pool holds `width`
    entries a row on average; a build that needs more stops the run (overflow).

    Each row starts with the pairs its slot *owns*: a neighbour that is not listed itself (a
    ghost) or comes later in the sorted order; `row_owned` says how many. Every pair of
    listed slots is owned by exactly one of the two, which lets a pair loop visit it once
    (fluid.FluidModel's striped schedule). `reach` is the largest j - k of an owned pair
    between listed slots: how far in the sorted order such a visit can write.
    """

    def __init__(self, grid: NeighbourGrid, radius: float, dx: float, capacity: int, rows: int,
                 column_major: bool = False, crowding: float = 1.3):
        self.grid = grid
        self.dim = grid.dim
        self.radius2 = float(radius) ** 2
        # the pool: `crowding` times the neighbours of the lattice within the radius, a row on
        # average (a mean over the rows, not the longest: the longest rows, at the plate's
        # edges in 3D, want 1.6 times); an air phase asks for its compression (air.max_compression)
        ball = math.pi * (radius / dx) ** 2 if self.dim == 2 else 4.0 / 3.0 * math.pi * (radius / dx) ** 3
        self.width = int(crowding * ball) + 8
        self.capacity = capacity  # sorted slots (fluid and ghosts)
        self.rows = max(int(rows), 1)  # at most this many listed slots (the fluid particles)
        self.column_major = column_major
        self.slice = 32 if column_major else 1
        self.n_slices = (self.rows + self.slice - 1) // self.slice
        self.scan_block = max(64, int(math.sqrt(capacity)))
        self.row_of = ti.field(ti.i32, capacity + 1)  # defined for listed slots (and [n]: the rows)
        self.row_block = ti.field(ti.i32, (capacity + self.scan_block - 1) // self.scan_block)
        self.built_n = ti.field(ti.i32, ())  # the slots [0, n) of the last build
        self.row_count = ti.field(ti.i32, self.rows)  # per row: its entries
        self.row_owned = ti.field(ti.i32, self.rows)  # per row: its owned pairs (first)
        self.slice_size = ti.field(ti.i32, self.n_slices)  # slice * its longest row
        self.slice_start = ti.field(ti.i32, self.n_slices + 1)  # where each slice starts in the pool
        self.slice_block = ti.field(ti.i32, (self.n_slices + self.scan_block - 1) // self.scan_block)
        self.reach = ti.field(ti.i32, ())
        self.table = ti.field(ti.i32, self.rows * self.width)  # the pool: entry m of a row at entry(first, m)
        self.overflow = ti.field(ti.i32, ())  # the entries wanted when they exceed the pool, else 0
        self.longest = ti.field(ti.i32, ())  # the longest row of the last build
        self.entries_built = ti.field(ti.i32, ())  # the pool's entries used by the last build

    def memory_bytes(self) -> int:
        return 4 * (self.rows * (self.width + 2) + self.capacity + 1 + self.row_block.shape[0]
                    + 2 * self.n_slices + 1 + self.slice_block.shape[0] + 6)

    def by_slot(self) -> dict:
        """The last build's lists by sorted slot, on the host (tests, diagnostics): `count`
        and `owned_count` (capacity,), `index` (capacity * width, row-major: slot k's entries
        at k * width + m); zeros for the slots without a list, as if every slot had a row of
        `width` (a longer row is refused)."""
        if int(self.longest[None]) > self.width:
            raise ValueError(f"a row of {int(self.longest[None])} entries: more than width {self.width}")
        n = int(self.built_n[None])
        first = self.row_of.to_numpy()[: n + 1]
        listed = np.flatnonzero(np.diff(first) == 1)
        rows = first[listed]
        table = self.table.to_numpy()
        count = np.zeros(self.capacity, dtype=np.int32)
        owned = np.zeros(self.capacity, dtype=np.int32)
        index = np.zeros((self.capacity, self.width), dtype=np.int32)
        count[listed] = self.row_count.to_numpy()[rows]
        owned[listed] = self.row_owned.to_numpy()[rows]
        starts = self.slice_start.to_numpy()
        for k, r in zip(listed, rows):
            place = starts[r // self.slice] + r % self.slice + self.slice * np.arange(count[k])
            index[k, : count[k]] = table[place]
        return dict(count=count, owned_count=owned, index=index.reshape(-1))

    # the same, one array each, as the fields were named when every slot had a row
    count = property(lambda self: _SlotView(self, "count"))
    owned_count = property(lambda self: _SlotView(self, "owned_count"))
    index = property(lambda self: _SlotView(self, "index"))

    @ti.func
    def first(self, row):
        """Where entry 0 of a row is stored in `table`."""
        return self.slice_start[row // self.slice] + row % self.slice

    @ti.func
    def entry(self, first, m):
        """Where entry m of the row whose entry 0 is at `first` is stored in `table`."""
        return first + m * self.slice

    @ti.func
    def entries(self, k, owned: ti.template()):
        """(first, entries) of listed slot k: where its row starts (entry(first, m)) and the
        length of its list, or with `owned` of its owned pairs (see the class)."""
        row = self.row_of[k]
        entries = 0
        if ti.static(owned):
            entries = self.row_owned[row]
        else:
            entries = self.row_count[row]
        return self.first(row), entries

    @ti.func
    def number_rows(self, tags: ti.template(), listed_tag: ti.template(), n):
        """row_of[k] = the number of listed slots before k, for k in [0, n]: blocks counted in
        parallel, the block sums serially, then the block offsets added (as exclusive_scan)."""
        block = ti.static(self.scan_block)
        n_blocks = (n + block - 1) // block
        for b in range(n_blocks):
            total = 0
            for k in range(b * block, ti.min((b + 1) * block, n)):
                self.row_of[k] = total
                if tags[k] == listed_tag:
                    total += 1
            self.row_block[b] = total
        ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
        for _ in range(1):
            running = 0
            for b in range(n_blocks):
                s = self.row_block[b]
                self.row_block[b] = running
                running += s
            self.row_of[n] = running
            self.built_n[None] = n
        for k in range(n):
            self.row_of[k] += self.row_block[k // block]

    @ti.func
    def search(self, positions: ti.template(), k, store: ti.template(), first):
        """The slots within the radius of slot k (k left out), in the grid's row order: their
        number; with `store`, also written to the row whose entry 0 is at `first`."""
        count = 0
        xi = positions[k]
        base = self.grid.cell_coord(xi)
        for group in range(self.grid.row_groups):
            for r in ti.static(range(self.grid.rows_unrolled)):
                span = self.grid.row_range(base, group * self.grid.rows_unrolled + r)
                for j in range(span[0], span[1]):
                    x_ij = xi - positions[j]
                    if x_ij.dot(x_ij) < self.radius2 and j != k:
                        if ti.static(store):
                            self.table[self.entry(first, count)] = j
                        count += 1
        return count

    @ti.func
    def build(self, positions: ti.template(), tags: ti.template(), listed_tag: ti.template(), n):
        """Lists for the slots [0, n) whose tag is `listed_tag`, from sorted-order positions
        (at most `rows` such slots)."""
        ti.loop_config(serialize=True)  # on the launching thread: no wake-up of the pool
        for _ in range(1):
            self.overflow[None] = 0
            self.reach[None] = 0
            self.longest[None] = 0
        self.number_rows(tags, listed_tag, n)
        for k in range(n):  # 1. each row's length
            if tags[k] == listed_tag:
                self.row_count[self.row_of[k]] = self.search(positions, k, False, 0)
        n_rows = self.row_of[n]
        n_slices = (n_rows + self.slice - 1) // self.slice
        for g in range(n_slices):  # 2. the slices' sizes, scanned into their offsets
            longest = 0
            for r in range(g * self.slice, ti.min((g + 1) * self.slice, n_rows)):
                longest = ti.max(longest, self.row_count[r])
            self.slice_size[g] = longest * self.slice
            ti.atomic_max(self.longest[None], longest)
        exclusive_scan(self.slice_size, self.slice_start, self.slice_block, n_slices, self.scan_block)
        ti.loop_config(serialize=True)
        for _ in range(1):
            used = self.slice_start[n_slices]
            self.entries_built[None] = used
            if used > ti.static(self.rows * self.width):  # (width, not the table's size: see the tests)
                self.overflow[None] = used
        for k in range(n):  # 3. the rows, owned pairs first (none when the pool is too small)
            if tags[k] == listed_tag:
                row = self.row_of[k]
                count = 0
                owned = 0
                if self.overflow[None] == 0:
                    first = self.first(row)
                    count = self.search(positions, k, True, first)
                    owned = self.put_owned_first(k, first, count, tags, listed_tag)
                self.row_count[row] = count
                self.row_owned[row] = owned

    @ti.func
    def put_owned_first(self, k, first, count, tags: ti.template(), listed_tag: ti.template()):
        """Reorder slot k's row (entry 0 at `first`) so that its owned pairs come first (see
        the class); their number. Also raises `reach` to this row's farthest owned listed neighbour."""
        owned = 0
        farthest = 0
        for m in range(count):
            j = self.table[self.entry(first, m)]
            if tags[j] != listed_tag or j > k:
                if tags[j] == listed_tag:
                    farthest = ti.max(farthest, j - k)
                self.table[self.entry(first, m)] = self.table[self.entry(first, owned)]
                self.table[self.entry(first, owned)] = j
                owned += 1
        if farthest > self.reach[None]:
            ti.atomic_max(self.reach[None], farthest)
        return owned


class _SlotView:
    """One array of NeighbourLists.by_slot() as a field-like object (`to_numpy()`)."""

    def __init__(self, lists: NeighbourLists, name: str):
        self.lists = lists
        self.name = name

    def to_numpy(self):
        return self.lists.by_slot()[self.name]
