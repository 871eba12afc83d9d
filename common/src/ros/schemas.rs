//! The ROS 2 message definitions (`ros2msg`, as rosbag2 stores them in MCAP schemas)
//! of the types pylonloc writes, so Foxglove and ROS 2 tools can decode the files
//! without the packages installed.

const SEPARATOR: &str =
    "================================================================================\n";

const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const TIME: &str = "int32 sec\nuint32 nanosec\n";

fn with_deps(main: &str, deps: &[(&str, &str)]) -> String {
    let mut out = main.to_owned();
    for (name, def) in deps {
        out.push_str(SEPARATOR);
        out.push_str(&format!("MSG: {name}\n{def}"));
    }
    out
}

pub fn point_cloud2() -> String {
    with_deps(
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n\
         bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
        &[
            ("std_msgs/Header", HEADER),
            ("builtin_interfaces/Time", TIME),
            (
                "sensor_msgs/PointField",
                "uint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\nuint8 INT32=5\n\
                 uint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\nstring name\nuint32 offset\n\
                 uint8 datatype\nuint32 count\n",
            ),
        ],
    )
}

const POSE_WITH_COVARIANCE: [(&str, &str); 4] = [
    (
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    ),
    (
        "geometry_msgs/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    ),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    (
        "geometry_msgs/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    ),
];

pub fn pose_with_covariance_stamped() -> String {
    let mut deps = vec![
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ];
    deps.extend(POSE_WITH_COVARIANCE);
    with_deps(
        "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose\n",
        &deps,
    )
}

pub fn uint8_multi_array() -> String {
    with_deps(
        "std_msgs/MultiArrayLayout layout\nuint8[] data\n",
        &[
            (
                "std_msgs/MultiArrayLayout",
                "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n",
            ),
            (
                "std_msgs/MultiArrayDimension",
                "string label\nuint32 size\nuint32 stride\n",
            ),
        ],
    )
}

pub fn odometry() -> String {
    with_deps(
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n",
        &[
            ("std_msgs/Header", HEADER),
            ("builtin_interfaces/Time", TIME),
            POSE_WITH_COVARIANCE[0],
            POSE_WITH_COVARIANCE[1],
            POSE_WITH_COVARIANCE[2],
            POSE_WITH_COVARIANCE[3],
            (
                "geometry_msgs/TwistWithCovariance",
                "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
            ),
            (
                "geometry_msgs/Twist",
                "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
            ),
            ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
        ],
    )
}
