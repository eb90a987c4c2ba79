//! The layout table of every simple_message frame palpate speaks ([`LAYOUTS`]): the one
//! description of each message that the codec (its accepted lengths), the docs' byte tables and the
//! snapshot tests read.

/// One field of a message layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLayout {
    /// Byte offset from the start of the frame (the length prefix is at 0).
    pub offset: usize,
    /// `int32` or `float32`.
    pub ty: &'static str,
    /// Field name and meaning.
    pub name: &'static str,
}

/// Layout of one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageLayout {
    /// Message name.
    pub name: &'static str,
    /// msg_type.
    pub msg_type: i32,
    /// comm_type / direction.
    pub usage: &'static str,
    /// Length prefix value.
    pub length: i32,
    /// Body fields (offsets 16 and up).
    pub fields: &'static [FieldLayout],
}

const fn f(offset: usize, ty: &'static str, name: &'static str) -> FieldLayout {
    FieldLayout { offset, ty, name }
}

/// Every message layout: the one table the docs and the snapshot tests pin.
pub const LAYOUTS: &[MessageLayout] = &[
    MessageLayout {
        name: "PING (empty)",
        msg_type: 1,
        usage: "request 2 / reply 3, either port",
        length: 12,
        fields: &[],
    },
    MessageLayout {
        name: "PING (dummy)",
        msg_type: 1,
        usage: "request 2 / reply 3, either port",
        length: 52,
        fields: &[f(16, "int32[10]", "dummy data (echoed)")],
    },
    MessageLayout {
        name: "JOINT_POSITION",
        msg_type: 10,
        usage: "topic 1 (state) / reply 3 to JOINT_TRAJ_PT",
        length: 56,
        fields: &[f(16, "int32", "seq"), f(20, "float32[10]", "joints_rad")],
    },
    MessageLayout {
        name: "JOINT_TRAJ_PT",
        msg_type: 11,
        usage: "request 2, PC → robot (only seq −4 STOP is honoured)",
        length: 64,
        fields: &[
            f(16, "int32", "seq (−4 STOP_TRAJECTORY)"),
            f(20, "float32[10]", "joints_rad"),
            f(60, "float32", "velocity_fraction"),
            f(64, "float32", "duration_s"),
        ],
    },
    MessageLayout {
        name: "STATUS",
        msg_type: 13,
        usage: "topic 1, robot → PC, state port",
        length: 40,
        fields: &[
            f(16, "int32", "drives_powered (−1/0/1)"),
            f(20, "int32", "e_stopped (−1/0/1)"),
            f(24, "int32", "error_code (facility×1000+n)"),
            f(28, "int32", "in_error (−1/0/1)"),
            f(32, "int32", "in_motion (−1/0/1)"),
            f(36, "int32", "mode (−1 unknown, 1 manual, 2 auto)"),
            f(40, "int32", "motion_possible (−1/0/1)"),
        ],
    },
    MessageLayout {
        name: "CART_MOVE",
        msg_type: 1400,
        usage: "request 2, PC → robot, motion port",
        length: 56,
        fields: &[
            f(16, "int32", "seq (previous + 1)"),
            f(20, "float32", "x_mm"),
            f(24, "float32", "y_mm"),
            f(28, "float32", "z_mm"),
            f(32, "float32", "w_deg"),
            f(36, "float32", "p_deg"),
            f(40, "float32", "r_deg"),
            f(44, "float32", "speed_mm_s"),
            f(48, "int32", "termination (0 FINE, 1..100 CNT)"),
            f(52, "int32", "uframe"),
            f(56, "int32", "utool"),
        ],
    },
    MessageLayout {
        name: "CART_MOVE_REPLY",
        msg_type: 1401,
        usage: "reply 3 (1 accepted / 2 rejected), robot → PC",
        length: 24,
        fields: &[
            f(16, "int32", "seq (echo)"),
            f(20, "int32", "reason (0 accepted)"),
            f(24, "int32", "alarm_code (0 none)"),
        ],
    },
    MessageLayout {
        name: "CART_STATE",
        msg_type: 1402,
        usage: "topic 1, robot → PC, state port",
        length: 48,
        fields: &[
            f(16, "int32", "seq (+1 per publication)"),
            f(20, "float32", "x_mm"),
            f(24, "float32", "y_mm"),
            f(28, "float32", "z_mm"),
            f(32, "float32", "w_deg"),
            f(36, "float32", "p_deg"),
            f(40, "float32", "r_deg"),
            f(44, "int32", "in_motion (0/1)"),
            f(48, "int32", "done_seq (last completed move, −1 none)"),
        ],
    },
    MessageLayout {
        name: "HEARTBEAT",
        msg_type: 1403,
        usage: "topic 1, both directions, motion port",
        length: 20,
        fields: &[
            f(16, "int32", "seq (+1 per heartbeat)"),
            f(20, "int32", "time_ms (sender clock, wrapping u32)"),
        ],
    },
    MessageLayout {
        name: "RESET",
        msg_type: 1404,
        usage: "request 2 PC → robot / reply 3 robot → PC",
        length: 20,
        fields: &[
            f(16, "int32", "seq (echo in reply)"),
            f(
                20,
                "int32",
                "alarm_code (remaining alarm in a failure reply)",
            ),
        ],
    },
    MessageLayout {
        name: "MOTION_DONE",
        msg_type: 1405,
        usage: "topic 1, robot → PC, motion port",
        length: 48,
        fields: &[
            f(16, "int32", "seq (of the move)"),
            f(20, "int32", "result (0 completed, 1 aborted)"),
            f(24, "int32", "alarm_code (0 none)"),
            f(28, "float32", "x_mm"),
            f(32, "float32", "y_mm"),
            f(36, "float32", "z_mm"),
            f(40, "float32", "w_deg"),
            f(44, "float32", "p_deg"),
            f(48, "float32", "r_deg"),
        ],
    },
];

/// [`LAYOUTS`] as a Markdown table (the table in `docs/protocol-fanuc.md`).
pub fn layout_table_markdown() -> String {
    let mut out = String::from(
        "| message | msg_type | usage | length | frame bytes | body fields (offset type name) |\n",
    );
    out.push_str("|---|---|---|---|---|---|\n");
    for m in LAYOUTS {
        let fields = if m.fields.is_empty() {
            String::from("(no body)")
        } else {
            m.fields
                .iter()
                .map(|fl| format!("{} {} {}", fl.offset, fl.ty, fl.name))
                .collect::<Vec<_>>()
                .join(" · ")
        };
        let frame = m.length + 4;
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            m.name, m.msg_type, m.usage, m.length, frame, fields
        ));
    }
    out
}
