"""The engine core: basis, metric, dynamics, boundary, problem, sensing, objective, solver."""
