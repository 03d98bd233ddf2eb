"""Orbits of a refined route that stay clear of its obstacles: each fly-around orbit whose
circle would cross an obstacle (or its safety margin) is flown smaller, or its target flown over,
with a warning naming it (route.orbit_radii_m; vlpa_planning.planner.fit_orbits)."""
from vlpa_interfaces.msg import Route

from vlpa_planning.grid import ObstacleGrid
from vlpa_planning.planner import fit_orbits


def fit_route_orbits(route: Route, grid: ObstacleGrid, visited_px, min_radius: float) -> None:
    """With fly_around, set route.orbit_radii_m so that no orbit crosses an obstacle or its
    safety margin, with a warning naming each target whose orbit is smaller than asked or
    dropped for a fly-over. `visited_px`: the targets in visiting order, pixels."""
    radius = route.options.orbit_radius_m
    if not route.options.fly_around or radius <= 0:
        return
    fit = fit_orbits(grid, visited_px, radius, min(min_radius, radius))
    route.orbit_radii_m = list(fit.radii)
    for k in fit.changed:
        i = route.order[k]
        target = route.targets[i]
        where = f'target {i} ({target.label}) at ({target.latitude:.6f}, {target.longitude:.6f})'
        flown = f'orbited at {fit.radii[k]:.1f} m' if fit.radii[k] > 0 else \
            f'flown over, not orbited: no circle of at least {min_radius:g} m about it is clear'
        route.warnings.append(f'{where}: its {radius:g} m orbit would cross an obstacle or its '
                              f'safety margin: {flown}')
