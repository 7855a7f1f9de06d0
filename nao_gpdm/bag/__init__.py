"""rosbag2 (MCAP) bags for nao_gpdm: writing, reading, recovery, info and datasets.

Needs the ``ros`` extra (mcap, mcap-ros2-support, rosbags, pyyaml), never rclpy.
Import from the submodules; nothing heavy is imported here.

Interface used by the nodes (E1 implements, E2 uses). Beyond the agreed contract:
``BagWriter(..., fsync=False, custom_data=None, ros_distro="jazzy")``;
``flush_interval_s=0``/``None`` disables time-based flushing; ``flush_if_due(now_ns=None)``
returns whether it flushed; ``add_topic(..., offered_qos_profiles=str | list[dict],
definition=None)``; ``BagMessage`` also has ``publish_time_ns`` and ``sequence``.

    # nao_gpdm/bag/writer.py
    class BagExistsError(FileExistsError)
    class BagWriteError(OSError)            # unwritable directory, disk full, closed writer
    class BagWriter:
        __init__(path, *, flush_interval_s=0.1, max_bag_size=0, max_bag_duration_s=0.0,
                 chunk_size=1 << 20, compression="none", fsync=False, custom_data=None,
                 ros_distro="jazzy")
        add_topic(name, msgtype, *, offered_qos_profiles="", type_description_hash="",
                  definition=None) -> None
        write(topic, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None
        flush() -> None
        flush_if_due(now_ns: int | None = None) -> bool
        close() -> None                     # idempotent; also a context manager
        message_count, file_paths, closed   # read-only properties
    # nao_gpdm/bag/qos.py
    qos_profiles_to_yaml(profiles: list[dict]) -> str     # MCAP channel metadata string
    qos_profiles_from_yaml(text: str | list) -> list[dict]
    # profile dict keys: history, depth, reliability, durability, deadline, lifespan,
    # liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions; policies as
    # rmw names ("keep_last", "reliable", "best_effort", "volatile", "transient_local",
    # "automatic", ...) or rmw enum ints; durations as int nanoseconds or {"sec", "nsec"}.
    # nao_gpdm/bag/reader.py
    read_messages(path, topics=None) -> Iterator[BagMessage]
    BagMessage(topic, msgtype, data: bytes, log_time_ns, publish_time_ns, sequence)
    bag_info(path) -> BagInfo               # metadata.yaml (or the MCAP summaries)
    # nao_gpdm/bag/recovery.py
    recover_bag(path) -> RecoveryReport
"""
