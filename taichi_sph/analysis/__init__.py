"""What a run's probe series mean: peaks, impulses, the acoustic-phase check, reports (of one run
file, of the seed's matrix), the numbers the studies read from a run, the plate's pressure map,
and the reference tables they are compared with. Numpy only; reads run files, never steps a
simulation."""
