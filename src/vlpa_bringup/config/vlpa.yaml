# Parameters of the vlpa graph, one section per node (any namespace). Every parameter is declared
# with a description in its node: `ros2 param describe /vlpa/<node> <name>` shows it.
/**:
  ros__parameters:
    # Shared by the TSP and A* nodes and the mission node's re-planning, so all plan on the
    # same grid.
    cell_size_px: 5.0
    safety_margin_m: 5.0
    # Shared by the pointing node (regions) and the planners (obstacles known only as points).
    obstacle_radius_px: 28.0
    # The A* node and re-planning: an orbit crossing an obstacle is flown smaller, down to
    # this (m), or its target flown over. Fixed wings: set their loiter radius.
    min_orbit_radius_m: 10.0
    # The mission node and the bridge write mission folders only under these (read at start;
    # `vlpa up --output-root DIR` sets them). Unset: vlpa_out in the graph's start directory,
    # and the system temp directory.
    # output_roots: [/data/missions]

/**/pointing:
  ros__parameters:
    backend: classical
    model: ""
    device: cpu
    dtype: float32
    load_in_4bit: false
    allow_download: false
    trust_remote_code: false
    remote_url: ""
    remote_reply_format: molmo
    instruction_parser: rules
    instruction_model: ""
    default_altitude_m: 100.0
    orbit_radius_m: 30.0
    # Areas are pointed at in windows: 0 / -1 take the backend's (classical: 1024 px of its
    # 1.5 m/px grid, overlapping by 192). More workers for a remote server serving in parallel,
    # or for a local VLM on a GPU, which generates the prompts of the windows in flight
    # together, batch_size at most.
    window_px: 0
    window_overlap_px: -1
    window_workers: 1
    batch_size: 8
    max_area_px: 1073741824   # largest GeoTIFF (1 Gpx); JPEG/PNG: 8192 px a side
    # Images are read only under these (read at start; `vlpa up --image-root DIR` sets them).
    # Unset: [/], anywhere.
    # image_roots: [/data/tiles]

/**/tsp:
  ros__parameters:
    tour: auto   # ordering objective; a mission returning home always gets its return leg
    time_budget_s: 0.3
    # Sorties (a flight limit): PyVRP's counted work, in seconds of a 2-core machine; 0: the
    # cut tour alone.
    routing_budget_s: 3.0

/**/astar:
  ros__parameters:
    smooth: true

/**/bridge:
  ros__parameters:
    connection_url: ""
    auto_upload: false
    firmware: ardupilot
    # home_alt_amsl_m: unset (NaN): AMSL missions need it (or a route home altitude)
    min_altitude_m: 10.0
    max_altitude_m: 120.0
    max_items: 700
    fence_margin_m: 30.0
    upload_fence: true
    # Obstacles are fence exclusion zones of at most this many vertices (simplified outward);
    # the whole fence at most fence_max_items (ArduPilot FENCE_TOTAL). Home is the rally point.
    fence_max_vertices: 12
    fence_max_items: 64
    upload_rally: true
    link_timeout_s: 3.0
    item_timeout_s: 1.0
    command_timeout_s: 1.5
    retries: 5
    mission_start_command: true
    cruise_speed_m_s: 10.0

/**/mission:
  ros__parameters:
    stage_timeout_s: 180.0
    mission_timeout_s: 900.0
    upload_timeout_s: 60.0
    replan_confirm: false   # true: mission/replan writes the new mission, the operator uploads
    replan_fix_max_age_s: 3.0
    replan_wait_s: 5.0   # longest wait to hear the progress and fix a re-plan's caller saw
    # A new Scene of the mission flown: re-plan it as mission/replan does (false: only logged;
    # anything on the network can publish a scene). Targets within this many metres match.
    replan_on_scene: false
    replan_scene_match_m: 25.0
