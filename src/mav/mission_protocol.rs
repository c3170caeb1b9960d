//! The MAVLink mission protocol (<https://mavlink.io/en/services/mission.html>) as a pure
//! state machine: a request and the time in, messages out. No sockets, no clocks: the caller
//! passes wall-clock time in seconds and calls [`MissionProtocol::tick`] periodically for the
//! timeouts. The vehicle's mission is reached through [`MissionHost`] (the autopilot core).
//!
//! What it does, for `mission_type` MISSION and FENCE (one state machine for both: every
//! upload, download and clear below is the same for the geofence, with the fence's own items,
//! checks and store; [`List`] says which list a transfer is about):
//! - **Upload** (GCS `MISSION_COUNT`, then the vehicle requests every item with
//!   `MISSION_REQUEST_INT` in order, then `MISSION_ACK`). Every item is checked as it arrives
//!   ([`MissionHost::check_item`]), the whole list once complete
//!   ([`MissionHost::replace_mission`]); the mission the vehicle had stays in force until a
//!   complete, valid upload replaces it. A lost item is re-requested after
//!   [`ITEM_TIMEOUT_S`], at most [`MAX_RETRIES`] times, then the upload is cancelled
//!   (`MAV_MISSION_OPERATION_CANCELLED`). A duplicate item is ignored; an item ahead of the
//!   expected one is dropped and the expected one re-requested (the spec: out-of-sequence is
//!   recoverable), counting as a retry, so a client that keeps skipping gets
//!   `MAV_MISSION_INVALID_SEQUENCE`. An item numbered beyond the announced count is a wrong
//!   count: `INVALID_SEQUENCE` at once. A bad item is refused with the `MAV_MISSION_RESULT` of
//!   its error (`UNSUPPORTED`, `UNSUPPORTED_FRAME`, `INVALID_PARAMn`, ...) and a STATUSTEXT
//!   naming the item and the reason. A new `MISSION_COUNT` from the uploading partner restarts
//!   its upload; one from another partner is `MAV_MISSION_DENIED` (one upload at a time). A
//!   `MISSION_ACK` from the partner during the upload cancels it. If our final ack is lost, the
//!   partner's resent last item gets it again. `MISSION_COUNT` 0 clears the mission.
//! - **Download** (`MISSION_REQUEST_LIST` -> `MISSION_COUNT`; `MISSION_REQUEST_INT`, or the
//!   legacy `MISSION_REQUEST`, -> `MISSION_ITEM_INT`; the GCS's final ack). Requests are
//!   answered in any order (MAVProxy asks for five at a time and sends no final ack), from a
//!   snapshot taken at `MISSION_REQUEST_LIST`, so an upload that completes meanwhile does not
//!   mix two missions in one download. `current` is set on the vehicle's current item.
//! - `MISSION_CLEAR_ALL` (MISSION or ALL), `MISSION_SET_CURRENT` and the command
//!   `MAV_CMD_DO_SET_MISSION_CURRENT` ([`MissionProtocol::set_current_command`]); success is
//!   announced by an immediate `MISSION_CURRENT` ([`Output::MissionCurrent`]). While one
//!   partner uploads, a clear or set-current from another is refused (`MAV_MISSION_DENIED`,
//!   `MAV_RESULT_DENIED` for the command, and a STATUSTEXT) until the upload completes, fails
//!   or times out; the uploading partner's own clear cancels its upload.
//! - **Store before ack**: a change of the mission ([`Output::MissionChanged`]) always comes
//!   before the `MISSION_ACK` that accepts it, so a caller that carries out outputs in order
//!   has written the mission store when the ground station hears "accepted".
//! - Fence (`MAV_MISSION_TYPE_FENCE`): the items are the geofence's
//!   (`balloon_flight::fence`: 5001-5004; a return point 5000 is `MAV_MISSION_UNSUPPORTED`),
//!   each checked as it arrives ([`MissionHost::check_fence_item`]) and the whole fence once
//!   complete ([`MissionHost::replace_fence`]: vertex counts, closed polygons), with the
//!   `MAV_MISSION_RESULT` of the problem and a STATUSTEXT naming the fence item; a change is
//!   [`Output::FenceChanged`] (persist the fence store) before its ack. Fence items have no
//!   current item (`current` 0). `MISSION_CLEAR_ALL` with ALL clears the mission and the fence.
//!   The vehicle advertises `MAV_PROTOCOL_CAPABILITY_MISSION_FENCE`.
//! - Rally points: downloads are empty (`MISSION_COUNT` 0), uploads of items are
//!   `MAV_MISSION_UNSUPPORTED` (a balloon cannot fly to a rally point), empty uploads and
//!   clears are accepted. QGroundControl only asks for them when the vehicle advertises the
//!   RALLY capability, which this one does not.
//! - Partial lists (`MISSION_WRITE_PARTIAL_LIST`, `MISSION_REQUEST_PARTIAL_LIST`, which
//!   MAVProxy's `wp move`/`wp changealt` use) are `MAV_MISSION_UNSUPPORTED`: upload the whole
//!   mission instead.
//!
//! Addressing: a request is for us if its target system is ours or 0 and its target component
//! ours, 0 or `MAV_COMP_ID_MISSIONPLANNER` (190, which older ground stations address); others
//! are ignored. Replies are addressed to the sender's system and component (MAVProxy drops
//! requests not addressed to its own ids). A partner is its system id, component id and route
//! (the link and address it talks from), so two clients with the same ids on different links
//! are told apart.
//!
//! Known limitations: no partial uploads; one upload at a time for the whole vehicle; the
//! opaque mission id (`MISSION_ACK`/`MISSION_COUNT.opaque_id`, `MISSION_CURRENT.mission_id`) is
//! a hash of the items ([`mission_id`]), not persisted separately.

use num_traits::FromPrimitive;

use super::codec::{RawMissionItem, RawPosition};
use super::dialect::{
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MavCmd,
    MavFrame, MavMessage, MavMissionResult, MavMissionType, MavResult,
};
use super::statustext::StatusSeverity;
use balloon_flight::autopilot::Autopilot;
use balloon_flight::fence::{FenceError, validate_fence_item};
use balloon_flight::mission::item::{MissionItem, has_location};
use balloon_flight::mission::validate::mav_mission_result as result;
use balloon_flight::mission::{MissionError, validate_item};

/// How long the vehicle waits for a requested item before requesting it again, s: the mission
/// protocol's recommended item timeout (250 ms).
pub const ITEM_TIMEOUT_S: f64 = 0.25;
/// Re-requests of one item before the upload is given up: the protocol's recommended maximum.
pub const MAX_RETRIES: u32 = 5;
/// A download snapshot is dropped this long after the partner's last request, s. Longer than
/// a client's whole retry budget (MAVSDK: 5 x 0.5 s; the spec's default 5 x 1.5 s).
pub const DOWNLOAD_SESSION_S: f64 = 10.0;
/// How long a duplicate of an accepted upload's last item gets the final ack again, s.
pub const FINAL_ACK_MEMORY_S: f64 = 10.0;
/// The largest mission accepted, items. A balloon mission has a handful; the bound keeps a
/// runaway client from holding the (single) upload slot for minutes.
pub const MAX_MISSION_ITEMS: u16 = 1000;
/// At most this many download snapshots are kept (one per partner); the oldest goes first.
const MAX_DOWNLOADS: usize = 8;
/// `MAV_COMP_ID_MISSIONPLANNER`, a target component some ground stations use for missions.
const COMP_ID_MISSIONPLANNER: u8 = 190;

/// `MAV_MISSION_TYPE` numbers.
pub mod mission_type {
    pub const MISSION: u8 = 0;
    pub const FENCE: u8 = 1;
    pub const RALLY: u8 = 2;
    pub const ALL: u8 = 255;
}

/// The lists the protocol transfers: the mission and the geofence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum List {
    Mission,
    Fence,
}

impl List {
    /// The list of a `mission_type`; `None` for rally points and unknown types.
    pub fn of(mission_type: u8) -> Option<Self> {
        match mission_type {
            mission_type::MISSION => Some(Self::Mission),
            mission_type::FENCE => Some(Self::Fence),
            _ => None,
        }
    }

    pub fn mission_type(self) -> u8 {
        match self {
            Self::Mission => mission_type::MISSION,
            Self::Fence => mission_type::FENCE,
        }
    }

    /// The word for it in the operator's messages.
    fn noun(self) -> &'static str {
        match self {
            Self::Mission => "mission",
            Self::Fence => "fence",
        }
    }
}

/// Why a list or one of its items was refused: the `MAV_MISSION_RESULT` and the reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Refused {
    pub code: u8,
    pub text: String,
}

impl From<&MissionError> for Refused {
    fn from(e: &MissionError) -> Self {
        Self {
            code: e.to_mav_mission_result(),
            text: e.to_string(),
        }
    }
}

impl From<&FenceError> for Refused {
    fn from(e: &FenceError) -> Self {
        Self {
            code: e.mav_mission_result,
            text: e.to_string(),
        }
    }
}

/// Who a request came from and where replies go. `R` is the caller's route (for the vehicle:
/// the link index and the peer address).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Peer<R> {
    pub system_id: u8,
    pub component_id: u8,
    pub route: R,
}

/// The target fields of a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    pub system_id: u8,
    pub component_id: u8,
}

/// A mission-protocol request, from any of the messages that carry one.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// `MISSION_COUNT`: an upload begins.
    Count { count: u16, mission_type: u8 },
    /// `MISSION_ITEM_INT` or the legacy `MISSION_ITEM` (x/y converted to the INT encoding).
    Item { item: MissionItem, mission_type: u8 },
    /// `MISSION_REQUEST_LIST`: a download begins.
    RequestList { mission_type: u8 },
    /// `MISSION_REQUEST_INT` or the legacy `MISSION_REQUEST`: send item `seq`.
    RequestItem { seq: u16, mission_type: u8 },
    /// `MISSION_ACK` from the ground station.
    Ack { result: u8, mission_type: u8 },
    /// `MISSION_CLEAR_ALL`.
    ClearAll { mission_type: u8 },
    /// `MISSION_SET_CURRENT`.
    SetCurrent { seq: u16 },
    /// `MISSION_WRITE_PARTIAL_LIST` / `MISSION_REQUEST_PARTIAL_LIST` (not supported).
    Partial { mission_type: u8 },
}

fn target(system_id: u8, component_id: u8) -> Target {
    Target {
        system_id,
        component_id,
    }
}

fn type_number(t: MavMissionType) -> u8 {
    t as u32 as u8
}

impl Request {
    /// The request a message carries and its target; `None` for messages of other protocols.
    // MISSION_ITEM and MISSION_REQUEST are deprecated, and the spec still asks vehicles to
    // accept them.
    #[allow(deprecated)]
    pub fn from_message(m: &MavMessage) -> Option<(Target, Request)> {
        Some(match m {
            MavMessage::MISSION_COUNT(d) => (
                target(d.target_system, d.target_component),
                Request::Count {
                    count: d.count,
                    mission_type: type_number(d.mission_type),
                },
            ),
            MavMessage::MISSION_ITEM_INT(d) => (
                target(d.target_system, d.target_component),
                Request::Item {
                    item: MissionItem {
                        seq: d.seq,
                        frame: d.frame as u32 as u8,
                        command: d.command as u32 as u16,
                        current: d.current != 0,
                        autocontinue: d.autocontinue != 0,
                        param1: d.param1,
                        param2: d.param2,
                        param3: d.param3,
                        param4: d.param4,
                        x: d.x,
                        y: d.y,
                        z: d.z,
                    },
                    mission_type: type_number(d.mission_type),
                },
            ),
            MavMessage::MISSION_ITEM(d) => {
                let (frame, command) = (d.frame as u32 as u8, d.command as u32 as u16);
                (
                    target(d.target_system, d.target_component),
                    Request::Item {
                        item: MissionItem {
                            seq: d.seq,
                            frame,
                            command,
                            current: d.current != 0,
                            autocontinue: d.autocontinue != 0,
                            param1: d.param1,
                            param2: d.param2,
                            param3: d.param3,
                            param4: d.param4,
                            x: float_position(command, frame, d.x),
                            y: float_position(command, frame, d.y),
                            z: d.z,
                        },
                        mission_type: type_number(d.mission_type),
                    },
                )
            }
            MavMessage::MISSION_REQUEST_LIST(d) => (
                target(d.target_system, d.target_component),
                Request::RequestList {
                    mission_type: type_number(d.mission_type),
                },
            ),
            MavMessage::MISSION_REQUEST_INT(d) => (
                target(d.target_system, d.target_component),
                Request::RequestItem {
                    seq: d.seq,
                    mission_type: type_number(d.mission_type),
                },
            ),
            MavMessage::MISSION_REQUEST(d) => (
                target(d.target_system, d.target_component),
                Request::RequestItem {
                    seq: d.seq,
                    mission_type: type_number(d.mission_type),
                },
            ),
            MavMessage::MISSION_ACK(d) => (
                target(d.target_system, d.target_component),
                Request::Ack {
                    result: d.mavtype as u32 as u8,
                    mission_type: type_number(d.mission_type),
                },
            ),
            MavMessage::MISSION_CLEAR_ALL(d) => (
                target(d.target_system, d.target_component),
                Request::ClearAll {
                    mission_type: type_number(d.mission_type),
                },
            ),
            MavMessage::MISSION_SET_CURRENT(d) => (
                target(d.target_system, d.target_component),
                Request::SetCurrent { seq: d.seq },
            ),
            MavMessage::MISSION_WRITE_PARTIAL_LIST(d) => (
                target(d.target_system, d.target_component),
                Request::Partial {
                    mission_type: type_number(d.mission_type),
                },
            ),
            MavMessage::MISSION_REQUEST_PARTIAL_LIST(d) => (
                target(d.target_system, d.target_component),
                Request::Partial {
                    mission_type: type_number(d.mission_type),
                },
            ),
            _ => return None,
        })
    }

    /// The request of an item the dialect could not parse (an unknown command, frame or
    /// mission type): it still takes part in the upload, to be refused with the right result.
    pub fn from_raw_item(r: &RawMissionItem) -> (Target, Request) {
        let (x, y) = match r.position {
            RawPosition::Int { x, y } => (x, y),
            RawPosition::Float { x, y } => (
                float_position(r.command, r.frame, x),
                float_position(r.command, r.frame, y),
            ),
        };
        (
            target(r.target_system, r.target_component),
            Request::Item {
                item: MissionItem {
                    seq: r.seq,
                    frame: r.frame,
                    command: r.command,
                    current: r.current != 0,
                    autocontinue: r.autocontinue != 0,
                    param1: r.params[0],
                    param2: r.params[1],
                    param3: r.params[2],
                    param4: r.params[3],
                    x,
                    y,
                    z: r.z,
                },
                mission_type: r.mission_type,
            },
        )
    }
}

/// A legacy `MISSION_ITEM` x/y (float) in the `MISSION_ITEM_INT` encoding: degrees * 1e7 for a
/// position in a global frame, the number itself otherwise (as MAVProxy converts); NaN becomes
/// `INT32_MAX`, MAVLink's "unset".
fn float_position(command: u16, frame: u8, value: f32) -> i32 {
    let global = matches!(frame, 0 | 3 | 5 | 6 | 10 | 11);
    let v = f64::from(value)
        * if has_location(command) && global {
            1e7
        } else {
            1.0
        };
    if v.is_nan() {
        i32::MAX
    } else {
        v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }
}

/// What the caller must do.
#[derive(Debug, Clone, PartialEq)]
// Outputs are a handful per request and consumed at once; boxing the message would only add
// an allocation per reply (the codec's `Inbound` makes the same choice).
#[allow(clippy::large_enum_variant)]
pub enum Output<R> {
    /// Send `message` to `to` (and only there).
    Reply { to: Peer<R>, message: MavMessage },
    /// The current item was set on request: broadcast `MISSION_CURRENT` now.
    MissionCurrent,
    /// The vehicle's mission was replaced or cleared: persist it.
    MissionChanged,
    /// The vehicle's geofence was replaced or cleared: persist it.
    FenceChanged,
    /// Tell the operator (STATUSTEXT).
    Notice {
        severity: StatusSeverity,
        text: String,
    },
}

/// The vehicle side of the mission: what the protocol reads and changes.
pub trait MissionHost {
    /// The mission in force.
    fn mission_items(&self) -> &[MissionItem];
    /// The item the mission is at.
    fn mission_current(&self) -> u16;
    /// Check item `index` of an upload of `count` items on its own.
    fn check_item(
        &self,
        index: usize,
        item: &MissionItem,
        count: usize,
    ) -> Result<(), MissionError>;
    /// Replace the mission with a complete upload if it is valid; keep it otherwise.
    fn replace_mission(&mut self, items: Vec<MissionItem>) -> Result<(), MissionError>;
    fn clear_mission(&mut self);
    fn set_mission_current(&mut self, seq: u16) -> Result<(), String>;
    /// The geofence in force, as fence items. A host without a fence has none.
    fn fence_items(&self) -> &[MissionItem] {
        &[]
    }
    /// Check fence item `index` on its own. A host without a fence refuses every item.
    fn check_fence_item(&self, index: usize, _item: &MissionItem) -> Result<(), Refused> {
        Err(Refused {
            code: result::UNSUPPORTED,
            text: format!("fence item {index}: this vehicle has no geofence"),
        })
    }
    /// Replace the geofence with a complete upload if it is valid (empty: clear it).
    fn replace_fence(&mut self, items: Vec<MissionItem>) -> Result<(), Refused> {
        if items.is_empty() {
            Ok(())
        } else {
            Err(Refused {
                code: result::UNSUPPORTED,
                text: "this vehicle has no geofence".into(),
            })
        }
    }
}

/// The items of `list`.
fn list_items<H: MissionHost>(host: &H, list: List) -> &[MissionItem] {
    match list {
        List::Mission => host.mission_items(),
        List::Fence => host.fence_items(),
    }
}

/// The item a download marks `current`: the mission's current item; none in a fence.
fn list_current<H: MissionHost>(host: &H, list: List) -> Option<u16> {
    match list {
        List::Mission => Some(host.mission_current()),
        List::Fence => None,
    }
}

fn check_list_item<H: MissionHost>(
    host: &H,
    list: List,
    index: usize,
    item: &MissionItem,
    count: usize,
) -> Result<(), Refused> {
    match list {
        List::Mission => host
            .check_item(index, item, count)
            .map_err(|e| Refused::from(&e)),
        List::Fence => host.check_fence_item(index, item),
    }
}

fn replace_list<H: MissionHost>(
    host: &mut H,
    list: List,
    items: Vec<MissionItem>,
) -> Result<(), Refused> {
    match list {
        List::Mission => host.replace_mission(items).map_err(|e| Refused::from(&e)),
        List::Fence => host.replace_fence(items),
    }
}

fn clear_list<H: MissionHost>(host: &mut H, list: List) {
    match list {
        List::Mission => host.clear_mission(),
        List::Fence => {
            // Clearing cannot fail: an empty fence is valid.
            let _ = host.replace_fence(Vec::new());
        }
    }
}

/// The output that persists `list`.
fn changed<R>(list: List) -> Output<R> {
    match list {
        List::Mission => Output::MissionChanged,
        List::Fence => Output::FenceChanged,
    }
}

impl MissionHost for Autopilot {
    fn mission_items(&self) -> &[MissionItem] {
        Autopilot::mission_items(self)
    }
    fn mission_current(&self) -> u16 {
        Autopilot::mission_current(self)
    }
    fn check_item(
        &self,
        index: usize,
        item: &MissionItem,
        count: usize,
    ) -> Result<(), MissionError> {
        validate_item(index, item, count, &self.limits()).map(|_| ())
    }
    fn replace_mission(&mut self, items: Vec<MissionItem>) -> Result<(), MissionError> {
        Autopilot::replace_mission(self, items)
    }
    fn clear_mission(&mut self) {
        Autopilot::clear_mission(self);
    }
    fn set_mission_current(&mut self, seq: u16) -> Result<(), String> {
        Autopilot::set_mission_current(self, seq).map_err(|e| e.to_string())
    }
    fn fence_items(&self) -> &[MissionItem] {
        Autopilot::fence_items(self)
    }
    fn check_fence_item(&self, index: usize, item: &MissionItem) -> Result<(), Refused> {
        validate_fence_item(index, item).map_err(|e| Refused::from(&e))
    }
    fn replace_fence(&mut self, items: Vec<MissionItem>) -> Result<(), Refused> {
        Autopilot::replace_fence(self, items).map_err(|e| Refused::from(&e))
    }
}

/// A short fingerprint of a mission (FNV-1a over every field); 0 only for no mission, as
/// MAVLink's `opaque_id` / `mission_id` want ("0: no mission or not supported").
pub fn mission_id(items: &[MissionItem]) -> u32 {
    if items.is_empty() {
        return 0;
    }
    let mut h: u32 = 0x811c_9dc5;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h = (h ^ u32::from(*b)).wrapping_mul(0x0100_0193);
        }
    };
    for i in items {
        eat(&i.seq.to_le_bytes());
        eat(&[i.frame, u8::from(i.current), u8::from(i.autocontinue)]);
        eat(&i.command.to_le_bytes());
        for f in [i.param1, i.param2, i.param3, i.param4, i.z] {
            eat(&f.to_bits().to_le_bytes());
        }
        eat(&i.x.to_le_bytes());
        eat(&i.y.to_le_bytes());
    }
    h.max(1)
}

#[derive(Debug, Clone)]
struct Upload<R> {
    list: List,
    partner: Peer<R>,
    count: u16,
    items: Vec<MissionItem>,
    /// When the expected item was last requested, s.
    requested_at_s: f64,
    /// Re-requests of the expected item so far.
    retries: u32,
}

/// The last upload that ended with our ack, to repeat the ack if the partner resends.
#[derive(Debug, Clone)]
struct Finished<R> {
    list: List,
    partner: Peer<R>,
    last_seq: u16,
    result: u8,
    opaque_id: u32,
    at_s: f64,
}

#[derive(Debug, Clone)]
struct Download<R> {
    list: List,
    partner: Peer<R>,
    items: Vec<MissionItem>,
    current: Option<u16>,
    last_s: f64,
}

/// The protocol state of one vehicle.
#[derive(Debug, Clone)]
pub struct MissionProtocol<R> {
    system_id: u8,
    component_id: u8,
    upload: Option<Upload<R>>,
    finished: Option<Finished<R>>,
    downloads: Vec<Download<R>>,
}

impl<R: Clone + PartialEq> MissionProtocol<R> {
    /// The protocol of the vehicle with these ids.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            upload: None,
            finished: None,
            downloads: Vec::new(),
        }
    }

    /// Whether an upload is in progress.
    pub fn uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// Whether another partner's upload is in progress, refusing `what` from `from` if so:
    /// `MAV_MISSION_DENIED` (when `mission_type` is given) and a STATUSTEXT. One upload at a
    /// time across ground stations: a clear, a new upload or a set-current from B must not
    /// change the mission under A's upload, which would then replace it anyway.
    fn busy_for(
        &self,
        from: &Peer<R>,
        what: &str,
        mission_type: Option<u8>,
        out: &mut Vec<Output<R>>,
    ) -> bool {
        let Some(up) = self.upload.as_ref().filter(|u| u.partner != *from) else {
            return false;
        };
        let text = format!(
            "{what} from {}/{} refused: an upload from {}/{} is in progress",
            from.system_id, from.component_id, up.partner.system_id, up.partner.component_id
        );
        if let Some(t) = mission_type {
            ack(out, from.clone(), result::DENIED, t, 0);
        }
        notice(out, StatusSeverity::Warning, text);
        true
    }

    fn for_us(&self, t: Target) -> bool {
        (t.system_id == 0 || t.system_id == self.system_id)
            && (t.component_id == 0
                || t.component_id == self.component_id
                || t.component_id == COMP_ID_MISSIONPLANNER)
    }

    /// Handles one request from `from` at wall-clock time `now_s`.
    pub fn handle<H: MissionHost>(
        &mut self,
        now_s: f64,
        from: Peer<R>,
        to: Target,
        request: Request,
        host: &mut H,
    ) -> Vec<Output<R>> {
        let mut out = Vec::new();
        if !self.for_us(to) {
            return out;
        }
        match request {
            Request::Count {
                count,
                mission_type,
            } => self.on_count(now_s, from, count, mission_type, host, &mut out),
            Request::Item { item, mission_type } => {
                self.on_item(now_s, from, item, mission_type, host, &mut out)
            }
            Request::RequestList { mission_type } => {
                self.on_request_list(now_s, from, mission_type, host, &mut out)
            }
            Request::RequestItem { seq, mission_type } => {
                self.on_request_item(now_s, from, seq, mission_type, host, &mut out)
            }
            Request::Ack {
                result: code,
                mission_type,
            } => self.on_ack(from, code, mission_type, &mut out),
            Request::ClearAll { mission_type } => {
                self.on_clear_all(from, mission_type, host, &mut out)
            }
            Request::SetCurrent { seq } => {
                if self.busy_for(&from, "MISSION_SET_CURRENT", None, &mut out) {
                    return out;
                }
                match host.set_mission_current(seq) {
                    Ok(()) => out.push(Output::MissionCurrent),
                    Err(e) => notice(
                        &mut out,
                        StatusSeverity::Error,
                        format!("MISSION_SET_CURRENT {seq} refused: {e}"),
                    ),
                }
            }
            Request::Partial { mission_type } => {
                ack(&mut out, from, result::UNSUPPORTED, mission_type, 0);
                notice(
                    &mut out,
                    StatusSeverity::Warning,
                    "partial mission lists are not supported: upload the whole mission",
                );
            }
        }
        out
    }

    /// `MAV_CMD_DO_SET_MISSION_CURRENT`: param1 the item (-1 or NaN: keep the current one),
    /// param2 "reset" (jump counters restart and a complete mission becomes active or paused
    /// on every set here, so it changes nothing). FAILED if the item does not exist.
    /// DENIED while another partner's upload is in progress.
    pub fn set_current_command<H: MissionHost>(
        &mut self,
        from: &Peer<R>,
        seq_param: f32,
        _reset_param: f32,
        host: &mut H,
    ) -> (MavResult, Vec<Output<R>>) {
        let mut out = Vec::new();
        if self.busy_for(from, "DO_SET_MISSION_CURRENT", None, &mut out) {
            return (MavResult::MAV_RESULT_DENIED, out);
        }
        let count = host.mission_items().len();
        let seq = if seq_param.is_nan() || seq_param == -1.0 {
            Some(host.mission_current())
        } else if seq_param.fract() == 0.0 && (0.0..65_536.0).contains(&seq_param) {
            Some(seq_param as u16)
        } else {
            None
        };
        match seq {
            Some(seq) if usize::from(seq) < count => match host.set_mission_current(seq) {
                Ok(()) => {
                    out.push(Output::MissionCurrent);
                    (MavResult::MAV_RESULT_ACCEPTED, out)
                }
                Err(e) => {
                    notice(
                        &mut out,
                        StatusSeverity::Error,
                        format!("DO_SET_MISSION_CURRENT refused: {e}"),
                    );
                    (MavResult::MAV_RESULT_FAILED, out)
                }
            },
            _ => {
                notice(
                    &mut out,
                    StatusSeverity::Error,
                    format!(
                        "DO_SET_MISSION_CURRENT {seq_param} refused: the mission has {count} items"
                    ),
                );
                (MavResult::MAV_RESULT_FAILED, out)
            }
        }
    }

    /// Timeouts at wall-clock time `now_s`: re-requests a lost item, gives up an upload after
    /// [`MAX_RETRIES`], forgets idle download snapshots.
    pub fn tick(&mut self, now_s: f64) -> Vec<Output<R>> {
        let mut out = Vec::new();
        if let Some(up) = &mut self.upload
            && now_s - up.requested_at_s >= ITEM_TIMEOUT_S
        {
            if up.retries >= MAX_RETRIES {
                let seq = up.items.len();
                let count = up.count;
                let partner = up.partner.clone();
                let list = up.list;
                self.upload = None;
                ack(
                    &mut out,
                    partner,
                    result::OPERATION_CANCELLED,
                    list.mission_type(),
                    0,
                );
                let noun = list.noun();
                notice(
                    &mut out,
                    StatusSeverity::Warning,
                    format!(
                        "{noun} upload timed out waiting for item {seq} of {count} \
                         ({MAX_RETRIES} re-requests); the previous {noun} stays"
                    ),
                );
            } else {
                up.retries += 1;
                up.requested_at_s = now_s;
                out.push(request_item(
                    up.partner.clone(),
                    up.items.len() as u16,
                    up.list,
                ));
            }
        }
        self.downloads
            .retain(|d| now_s - d.last_s < DOWNLOAD_SESSION_S);
        if self
            .finished
            .as_ref()
            .is_some_and(|f| now_s - f.at_s > FINAL_ACK_MEMORY_S)
        {
            self.finished = None;
        }
        out
    }

    fn on_count<H: MissionHost>(
        &mut self,
        now_s: f64,
        from: Peer<R>,
        count: u16,
        mission_type: u8,
        host: &mut H,
        out: &mut Vec<Output<R>>,
    ) {
        let list = match (List::of(mission_type), mission_type) {
            (Some(list), _) => list,
            (None, mission_type::RALLY) => {
                if count == 0 {
                    ack(out, from, result::ACCEPTED, mission_type, 0);
                } else {
                    ack(out, from, result::UNSUPPORTED, mission_type, 0);
                    notice(
                        out,
                        StatusSeverity::Warning,
                        "rally points refused: a balloon cannot steer horizontally",
                    );
                }
                return;
            }
            (None, other) => {
                ack(out, from, result::UNSUPPORTED, other, 0);
                return;
            }
        };
        let noun = list.noun();
        if self.busy_for(&from, &format!("{noun} upload"), Some(mission_type), out) {
            return;
        }
        if self.upload.take().is_some() {
            notice(
                out,
                StatusSeverity::Notice,
                format!("{noun} upload restarted by a new MISSION_COUNT"),
            );
        }
        self.finished = None;
        if count == 0 {
            clear_list(host, list);
            // Stored before it is acknowledged: an ack promises the list survives a crash.
            out.push(changed(list));
            ack(out, from, result::ACCEPTED, mission_type, 0);
            return;
        }
        if count > MAX_MISSION_ITEMS {
            ack(out, from, result::NO_SPACE, mission_type, 0);
            notice(
                out,
                StatusSeverity::Warning,
                format!(
                    "{noun} of {count} items refused: at most {MAX_MISSION_ITEMS}; \
                     the previous {noun} stays"
                ),
            );
            return;
        }
        out.push(request_item(from.clone(), 0, list));
        self.upload = Some(Upload {
            list,
            partner: from,
            count,
            items: Vec::with_capacity(usize::from(count)),
            requested_at_s: now_s,
            retries: 0,
        });
    }

    fn on_item<H: MissionHost>(
        &mut self,
        now_s: f64,
        from: Peer<R>,
        item: MissionItem,
        mission_type: u8,
        host: &mut H,
        out: &mut Vec<Output<R>>,
    ) {
        let Some(list) = List::of(mission_type) else {
            ack(out, from, result::UNSUPPORTED, mission_type, 0);
            return;
        };
        let noun = list.noun();
        let Some(up) = self.upload.as_mut() else {
            // No upload: if our final ack was lost, the partner resends its last item.
            if let Some(f) = &self.finished
                && f.list == list
                && f.partner == from
                && f.last_seq == item.seq
                && now_s - f.at_s <= FINAL_ACK_MEMORY_S
            {
                ack(out, from, f.result, mission_type, f.opaque_id);
            }
            return;
        };
        if up.partner != from || up.list != list {
            ack(out, from, result::DENIED, mission_type, 0);
            return;
        }
        let expected = up.items.len() as u16;
        if item.seq >= up.count {
            let count = up.count;
            self.upload = None;
            ack(out, from, result::INVALID_SEQUENCE, mission_type, 0);
            notice(
                out,
                StatusSeverity::Warning,
                format!(
                    "{noun} upload refused: item seq {} but MISSION_COUNT said {count} items; \
                     the previous {noun} stays",
                    item.seq
                ),
            );
            return;
        }
        if item.seq < expected {
            return; // a duplicate of an item we have
        }
        if item.seq > expected {
            up.retries += 1;
            if up.retries > MAX_RETRIES {
                self.upload = None;
                ack(out, from, result::INVALID_SEQUENCE, mission_type, 0);
                notice(
                    out,
                    StatusSeverity::Warning,
                    format!(
                        "{noun} upload refused: items keep arriving out of order (got {}, \
                         expected {expected}); the previous {noun} stays",
                        item.seq
                    ),
                );
            } else {
                up.requested_at_s = now_s;
                out.push(request_item(from, expected, list));
            }
            return;
        }
        if let Err(e) = check_list_item(
            host,
            list,
            usize::from(item.seq),
            &item,
            usize::from(up.count),
        ) {
            self.upload = None;
            refuse(out, from, list, &e);
            return;
        }
        up.items.push(item);
        up.retries = 0;
        up.requested_at_s = now_s;
        if up.items.len() < usize::from(up.count) {
            let next = up.items.len() as u16;
            out.push(request_item(from, next, list));
            return;
        }
        let Some(up) = self.upload.take() else {
            return;
        };
        let n = up.items.len();
        let (code, opaque_id) = match replace_list(host, list, up.items) {
            Ok(()) => {
                let id = mission_id(list_items(host, list));
                // Stored before it is acknowledged: an ack promises the list survives a
                // crash (if the store cannot be written the vehicle flies it anyway and says
                // so; the caller's MissionChanged / FenceChanged handling sends that notice).
                out.push(changed(list));
                ack(out, from.clone(), result::ACCEPTED, mission_type, id);
                notice(
                    out,
                    StatusSeverity::Info,
                    format!("{noun} upload of {n} items complete"),
                );
                (result::ACCEPTED, id)
            }
            Err(e) => {
                let code = e.code;
                refuse(out, from.clone(), list, &e);
                (code, 0)
            }
        };
        self.finished = Some(Finished {
            list,
            partner: from,
            last_seq: up.count - 1,
            result: code,
            opaque_id,
            at_s: now_s,
        });
    }

    fn on_request_list<H: MissionHost>(
        &mut self,
        now_s: f64,
        from: Peer<R>,
        mission_type: u8,
        host: &H,
        out: &mut Vec<Output<R>>,
    ) {
        match (List::of(mission_type), mission_type) {
            (Some(list), _) => {
                let items = list_items(host, list).to_vec();
                let id = mission_id(&items);
                out.push(Output::Reply {
                    to: from.clone(),
                    message: count_message(&from, items.len() as u16, mission_type, id),
                });
                self.downloads
                    .retain(|d| d.partner != from || d.list != list);
                if !items.is_empty() {
                    if self.downloads.len() >= MAX_DOWNLOADS {
                        self.downloads.remove(0);
                    }
                    self.downloads.push(Download {
                        list,
                        partner: from,
                        items,
                        current: list_current(host, list),
                        last_s: now_s,
                    });
                }
            }
            (None, mission_type::RALLY) => out.push(Output::Reply {
                to: from.clone(),
                message: count_message(&from, 0, mission_type, 0),
            }),
            (None, other) => ack(out, from, result::UNSUPPORTED, other, 0),
        }
    }

    fn on_request_item<H: MissionHost>(
        &mut self,
        now_s: f64,
        from: Peer<R>,
        seq: u16,
        mission_type: u8,
        host: &H,
        out: &mut Vec<Output<R>>,
    ) {
        let Some(list) = List::of(mission_type) else {
            // The rally list is empty: there is no item to send.
            ack(out, from, result::INVALID_SEQUENCE, mission_type, 0);
            return;
        };
        let noun = list.noun();
        let (items, current) = match self
            .downloads
            .iter_mut()
            .find(|d| d.partner == from && d.list == list)
        {
            Some(d) => {
                d.last_s = now_s;
                (&d.items[..], d.current)
            }
            None => (list_items(host, list), list_current(host, list)),
        };
        match items.get(usize::from(seq)) {
            Some(item) => match item_message(&from, item, Some(seq) == current, list) {
                Some(message) => out.push(Output::Reply { to: from, message }),
                None => {
                    ack(out, from, result::ERROR, mission_type, 0);
                    notice(
                        out,
                        StatusSeverity::Error,
                        format!("{noun} item {seq} cannot be encoded in this dialect"),
                    );
                }
            },
            None => {
                let n = items.len();
                ack(out, from, result::INVALID_SEQUENCE, mission_type, 0);
                notice(
                    out,
                    StatusSeverity::Warning,
                    format!("{noun} item {seq} requested: the {noun} has {n} items"),
                );
            }
        }
    }

    fn on_ack(&mut self, from: Peer<R>, code: u8, mission_type: u8, out: &mut Vec<Output<R>>) {
        let list = List::of(mission_type);
        if let Some(up) = self
            .upload
            .as_ref()
            .filter(|u| u.partner == from && Some(u.list) == list)
        {
            let noun = up.list.noun();
            self.upload = None;
            notice(
                out,
                StatusSeverity::Notice,
                format!(
                    "{noun} upload cancelled by the ground station (MISSION_ACK {code}); \
                     the previous {noun} stays"
                ),
            );
            return;
        }
        // The end of a download.
        self.downloads
            .retain(|d| d.partner != from || Some(d.list) != list);
    }

    fn on_clear_all<H: MissionHost>(
        &mut self,
        from: Peer<R>,
        mission_type: u8,
        host: &mut H,
        out: &mut Vec<Output<R>>,
    ) {
        match mission_type {
            mission_type::MISSION | mission_type::FENCE | mission_type::ALL => {
                let lists: &[List] = match mission_type {
                    mission_type::MISSION => &[List::Mission],
                    mission_type::FENCE => &[List::Fence],
                    _ => &[List::Mission, List::Fence],
                };
                if self.busy_for(&from, "clear", Some(mission_type), out) {
                    return;
                }
                // The uploading partner's own clear cancels its upload.
                self.upload = None;
                self.finished = None;
                for &list in lists {
                    clear_list(host, list);
                    out.push(changed(list)); // stored before it is acknowledged
                }
                ack(out, from, result::ACCEPTED, mission_type, 0);
            }
            mission_type::RALLY => ack(out, from, result::ACCEPTED, mission_type, 0),
            other => ack(out, from, result::UNSUPPORTED, other, 0),
        }
    }
}

fn notice<R>(out: &mut Vec<Output<R>>, severity: StatusSeverity, text: impl Into<String>) {
    out.push(Output::Notice {
        severity,
        text: text.into(),
    });
}

/// The ack refusing an upload of `list` for `e`, and the STATUSTEXT naming the item and the
/// reason.
fn refuse<R>(out: &mut Vec<Output<R>>, to: Peer<R>, list: List, e: &Refused) {
    ack(out, to, e.code, list.mission_type(), 0);
    let noun = list.noun();
    notice(
        out,
        StatusSeverity::Warning,
        format!(
            "{noun} upload refused: {}; the previous {noun} stays",
            e.text
        ),
    );
}

fn mission_type_enum(t: u8) -> MavMissionType {
    MavMissionType::from_u8(t).unwrap_or(MavMissionType::MAV_MISSION_TYPE_MISSION)
}

fn ack<R>(out: &mut Vec<Output<R>>, to: Peer<R>, code: u8, mission_type: u8, opaque_id: u32) {
    let message = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: to.system_id,
        target_component: to.component_id,
        mavtype: MavMissionResult::from_u8(code).unwrap_or(MavMissionResult::MAV_MISSION_ERROR),
        mission_type: mission_type_enum(mission_type),
        opaque_id,
    });
    out.push(Output::Reply { to, message });
}

fn request_item<R>(to: Peer<R>, seq: u16, list: List) -> Output<R> {
    let message = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: to.system_id,
        target_component: to.component_id,
        mission_type: mission_type_enum(list.mission_type()),
    });
    Output::Reply { to, message }
}

fn count_message<R>(to: &Peer<R>, count: u16, mission_type: u8, opaque_id: u32) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: to.system_id,
        target_component: to.component_id,
        mission_type: mission_type_enum(mission_type),
        opaque_id,
    })
}

/// `MISSION_ITEM_INT` for a stored item; `None` if its command or frame is not in the
/// dialect (validation admits only commands and frames that are).
fn item_message<R>(
    to: &Peer<R>,
    item: &MissionItem,
    current: bool,
    list: List,
) -> Option<MavMessage> {
    Some(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: item.param1,
        param2: item.param2,
        param3: item.param3,
        param4: item.param4,
        x: item.x,
        y: item.y,
        z: item.z,
        seq: item.seq,
        command: MavCmd::from_u16(item.command)?,
        target_system: to.system_id,
        target_component: to.component_id,
        frame: MavFrame::from_u8(item.frame)?,
        current: u8::from(current),
        autocontinue: u8::from(item.autocontinue),
        mission_type: mission_type_enum(list.mission_type()),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use balloon_flight::autopilot::Settings;
    use balloon_flight::mission::item::{cmd, frame};
    use balloon_flight::vehicle::VehicleParams;

    type Out = Output<u8>;

    /// A ground station: system 255, component 190, route `route`.
    fn gcs(route: u8) -> Peer<u8> {
        Peer {
            system_id: 255,
            component_id: 190,
            route,
        }
    }

    const US: Target = Target {
        system_id: 1,
        component_id: 1,
    };

    fn vehicle() -> (MissionProtocol<u8>, Autopilot) {
        (
            MissionProtocol::new(1, 1),
            Autopilot::new(VehicleParams::default(), Settings::default()),
        )
    }

    fn takeoff(seq: u16, z: f32) -> MissionItem {
        MissionItem {
            seq,
            frame: frame::GLOBAL_INT,
            command: cmd::NAV_TAKEOFF,
            autocontinue: true,
            z,
            ..Default::default()
        }
    }

    fn loiter(seq: u16, z: f32) -> MissionItem {
        MissionItem {
            seq,
            frame: frame::GLOBAL_RELATIVE_ALT_INT,
            command: cmd::NAV_LOITER_TIME,
            autocontinue: true,
            param1: 60.0,
            x: 473_977_418,
            y: 85_455_939,
            z,
            ..Default::default()
        }
    }

    fn mission(n: u16) -> Vec<MissionItem> {
        (0..n)
            .map(|i| {
                if i == 0 {
                    takeoff(0, 15_000.0)
                } else {
                    loiter(i, 10_000.0 + f32::from(i))
                }
            })
            .collect()
    }

    fn count(n: u16) -> Request {
        Request::Count {
            count: n,
            mission_type: mission_type::MISSION,
        }
    }

    fn item(i: MissionItem) -> Request {
        Request::Item {
            item: i,
            mission_type: mission_type::MISSION,
        }
    }

    /// The (route, message) pairs of the replies.
    fn replies(out: &[Out]) -> Vec<(u8, MavMessage)> {
        out.iter()
            .filter_map(|o| match o {
                Output::Reply { to, message } => Some((to.route, message.clone())),
                _ => None,
            })
            .collect()
    }

    /// The only reply, which must be a MISSION_REQUEST_INT to `route`: its seq.
    fn requested(out: &[Out], route: u8) -> u16 {
        match replies(out).as_slice() {
            [(r, MavMessage::MISSION_REQUEST_INT(d))] if *r == route => {
                assert_eq!((d.target_system, d.target_component), (255, 190));
                assert_eq!(d.mission_type, MavMissionType::MAV_MISSION_TYPE_MISSION);
                d.seq
            }
            other => panic!("expected one MISSION_REQUEST_INT to {route}, got {other:?}"),
        }
    }

    /// The only reply, which must be a MISSION_ACK: its result and mission type.
    fn acked(out: &[Out]) -> (MavMissionResult, MavMissionType) {
        match replies(out).as_slice() {
            [(_, MavMessage::MISSION_ACK(d))] => {
                assert_eq!((d.target_system, d.target_component), (255, 190));
                (d.mavtype, d.mission_type)
            }
            other => panic!("expected one MISSION_ACK, got {other:?}"),
        }
    }

    fn notices(out: &[Out]) -> Vec<String> {
        out.iter()
            .filter_map(|o| match o {
                Output::Notice { text, .. } => Some(text.clone()),
                _ => None,
            })
            .collect()
    }

    /// Uploads `items` from route 0 without loss, checking every request; the final outputs.
    fn upload(p: &mut MissionProtocol<u8>, ap: &mut Autopilot, items: &[MissionItem]) -> Vec<Out> {
        let n = items.len() as u16;
        let out = p.handle(0.0, gcs(0), US, count(n), ap);
        if n == 0 {
            return out;
        }
        assert_eq!(requested(&out, 0), 0);
        let mut last = Vec::new();
        for (i, it) in items.iter().enumerate() {
            last = p.handle(0.01 * i as f64, gcs(0), US, item(*it), ap);
            if i + 1 < items.len() {
                assert_eq!(usize::from(requested(&last, 0)), i + 1);
            }
        }
        last
    }

    const ACCEPTED: MavMissionResult = MavMissionResult::MAV_MISSION_ACCEPTED;

    #[test]
    fn upload_requests_every_item_in_order_and_installs_the_mission() {
        let (mut p, mut ap) = vehicle();
        let out = upload(&mut p, &mut ap, &mission(3));
        assert_eq!(acked(&out).0, ACCEPTED);
        assert!(out.contains(&Output::MissionChanged));
        assert_eq!(ap.mission_items(), &mission(3)[..]);
        assert!(!p.uploading());
        // The accepted ack carries the mission's id, the one MISSION_COUNT will carry too.
        let [(_, MavMessage::MISSION_ACK(a))] = &replies(&out)[..] else {
            panic!()
        };
        assert_eq!(a.opaque_id, mission_id(&mission(3)));
        assert_ne!(a.opaque_id, 0);
    }

    #[test]
    fn a_lost_item_is_re_requested_after_the_item_timeout() {
        let (mut p, mut ap) = vehicle();
        assert_eq!(
            requested(&p.handle(10.0, gcs(0), US, count(2), &mut ap), 0),
            0
        );
        // Item 0 lost: nothing before the timeout, then the same request again.
        assert!(p.tick(10.0 + ITEM_TIMEOUT_S * 0.9).is_empty());
        assert_eq!(requested(&p.tick(10.0 + ITEM_TIMEOUT_S), 0), 0);
        let out = p.handle(10.3, gcs(0), US, item(mission(2)[0]), &mut ap);
        assert_eq!(requested(&out, 0), 1);
        // The timer restarted with the new request.
        assert!(p.tick(10.3 + ITEM_TIMEOUT_S * 0.9).is_empty());
        assert_eq!(requested(&p.tick(10.3 + ITEM_TIMEOUT_S), 0), 1);
        let out = p.handle(10.6, gcs(0), US, item(mission(2)[1]), &mut ap);
        assert_eq!(acked(&out).0, ACCEPTED);
        assert_eq!(ap.mission_items().len(), 2);
    }

    #[test]
    fn an_upload_that_stops_answering_is_cancelled_after_the_retries_and_the_old_mission_stays() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(2));
        let _ = p.handle(100.0, gcs(0), US, count(3), &mut ap);
        let _ = p.handle(100.1, gcs(0), US, item(mission(3)[0]), &mut ap);
        let mut t = 100.1;
        for _ in 0..MAX_RETRIES {
            t += ITEM_TIMEOUT_S;
            assert_eq!(requested(&p.tick(t), 0), 1);
        }
        t += ITEM_TIMEOUT_S;
        let out = p.tick(t);
        assert_eq!(
            acked(&out).0,
            MavMissionResult::MAV_MISSION_OPERATION_CANCELLED
        );
        assert!(notices(&out)[0].contains("timed out"), "{out:?}");
        assert!(!p.uploading());
        assert_eq!(ap.mission_items(), &mission(2)[..], "the old mission stays");
        assert!(p.tick(t + 10.0).is_empty());
    }

    #[test]
    fn duplicates_are_ignored() {
        let (mut p, mut ap) = vehicle();
        let m = mission(3);
        let _ = p.handle(0.0, gcs(0), US, count(3), &mut ap);
        assert_eq!(
            requested(&p.handle(0.0, gcs(0), US, item(m[0]), &mut ap), 0),
            1
        );
        assert!(p.handle(0.0, gcs(0), US, item(m[0]), &mut ap).is_empty());
        assert_eq!(
            requested(&p.handle(0.0, gcs(0), US, item(m[1]), &mut ap), 0),
            2
        );
        assert!(p.handle(0.0, gcs(0), US, item(m[1]), &mut ap).is_empty());
        assert_eq!(
            acked(&p.handle(0.0, gcs(0), US, item(m[2]), &mut ap)).0,
            ACCEPTED
        );
        assert_eq!(ap.mission_items(), &m[..]);
    }

    #[test]
    fn an_item_ahead_is_dropped_and_the_expected_one_re_requested() {
        let (mut p, mut ap) = vehicle();
        let m = mission(3);
        let _ = p.handle(0.0, gcs(0), US, count(3), &mut ap);
        assert_eq!(
            requested(&p.handle(0.0, gcs(0), US, item(m[2]), &mut ap), 0),
            0
        );
        assert_eq!(
            requested(&p.handle(0.0, gcs(0), US, item(m[0]), &mut ap), 0),
            1
        );
        assert_eq!(
            requested(&p.handle(0.0, gcs(0), US, item(m[1]), &mut ap), 0),
            2
        );
        assert_eq!(
            acked(&p.handle(0.0, gcs(0), US, item(m[2]), &mut ap)).0,
            ACCEPTED
        );
        assert_eq!(ap.mission_items(), &m[..]);
    }

    #[test]
    fn items_that_keep_arriving_out_of_order_end_with_invalid_sequence() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(1));
        let m = mission(3);
        let _ = p.handle(0.0, gcs(0), US, count(3), &mut ap);
        for _ in 0..MAX_RETRIES {
            assert_eq!(
                requested(&p.handle(0.0, gcs(0), US, item(m[1]), &mut ap), 0),
                0
            );
        }
        let out = p.handle(0.0, gcs(0), US, item(m[1]), &mut ap);
        assert_eq!(
            acked(&out).0,
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
        );
        assert_eq!(ap.mission_items(), &mission(1)[..]);
    }

    #[test]
    fn an_item_beyond_the_announced_count_is_a_wrong_count() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(1));
        let _ = p.handle(0.0, gcs(0), US, count(2), &mut ap);
        let _ = p.handle(0.0, gcs(0), US, item(mission(3)[0]), &mut ap);
        let out = p.handle(0.0, gcs(0), US, item(mission(3)[2]), &mut ap);
        assert_eq!(
            acked(&out).0,
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
        );
        assert!(notices(&out)[0].contains("MISSION_COUNT said 2"), "{out:?}");
        assert!(!p.uploading());
        assert_eq!(ap.mission_items(), &mission(1)[..]);
    }

    #[test]
    fn a_new_mission_count_from_the_partner_restarts_its_upload() {
        let (mut p, mut ap) = vehicle();
        let _ = p.handle(0.0, gcs(0), US, count(3), &mut ap);
        let _ = p.handle(0.0, gcs(0), US, item(mission(3)[0]), &mut ap);
        let out = p.handle(0.1, gcs(0), US, count(2), &mut ap);
        assert_eq!(requested(&out, 0), 0);
        assert!(notices(&out)[0].contains("restarted"));
        let out = upload(&mut p, &mut ap, &mission(2));
        assert_eq!(acked(&out).0, ACCEPTED);
        assert_eq!(ap.mission_items(), &mission(2)[..]);
    }

    #[test]
    fn a_second_partner_is_denied_while_an_upload_is_in_progress() {
        let (mut p, mut ap) = vehicle();
        let m = mission(2);
        let _ = p.handle(0.0, gcs(0), US, count(2), &mut ap);
        // Same ids on another route are another partner, and so are other ids.
        let other_ids = Peer {
            system_id: 245,
            component_id: 190,
            route: 0,
        };
        for intruder in [gcs(1), other_ids] {
            let out = p.handle(0.0, intruder.clone(), US, count(1), &mut ap);
            let [(route, MavMessage::MISSION_ACK(a))] = &replies(&out)[..] else {
                panic!("{out:?}")
            };
            assert_eq!(*route, intruder.route);
            assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_DENIED);
            assert_eq!(a.target_system, intruder.system_id);
            let out = p.handle(0.0, intruder, US, item(m[0]), &mut ap);
            let [(_, MavMessage::MISSION_ACK(a))] = &replies(&out)[..] else {
                panic!("{out:?}")
            };
            assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_DENIED);
        }
        // The first partner goes on undisturbed.
        assert_eq!(
            requested(&p.handle(0.0, gcs(0), US, item(m[0]), &mut ap), 0),
            1
        );
        assert_eq!(
            acked(&p.handle(0.0, gcs(0), US, item(m[1]), &mut ap)).0,
            ACCEPTED
        );
    }

    #[test]
    fn bad_items_are_refused_with_their_result_and_the_old_mission_stays() {
        use MavMissionResult::*;
        let good = mission(2);
        let mut unsupported = takeoff(1, 15_000.0);
        unsupported.command = 178; // DO_CHANGE_SPEED
        let mut local = takeoff(1, 15_000.0);
        local.frame = 1; // LOCAL_NED
        let nan = takeoff(1, f32::NAN);
        let high = takeoff(1, 30_000.0);
        let mut jump = takeoff(1, 0.0);
        jump.command = cmd::DO_JUMP;
        jump.param1 = 7.0; // beyond the 2 items announced
        for (bad, want, why) in [
            (unsupported, MAV_MISSION_UNSUPPORTED, "command 178"),
            (local, MAV_MISSION_UNSUPPORTED_FRAME, "frame 1"),
            (nan, MAV_MISSION_INVALID_PARAM7, "not a finite number"),
            (
                high,
                MAV_MISSION_INVALID_PARAM7,
                "above the vehicle ceiling",
            ),
            (jump, MAV_MISSION_INVALID_PARAM1, "DO_JUMP target 7"),
        ] {
            let (mut p, mut ap) = vehicle();
            upload(&mut p, &mut ap, &good);
            let _ = p.handle(1.0, gcs(0), US, count(2), &mut ap);
            let _ = p.handle(1.0, gcs(0), US, item(good[0]), &mut ap);
            let out = p.handle(1.0, gcs(0), US, item(bad), &mut ap);
            assert_eq!(acked(&out).0, want, "{why}");
            let text = &notices(&out)[0];
            assert!(
                text.contains("mission item 1") && text.contains(why),
                "{why}: {text}"
            );
            assert!(!p.uploading());
            assert_eq!(
                ap.mission_items(),
                &good[..],
                "{why}: the old mission stays"
            );
        }
    }

    #[test]
    fn counts_out_of_range_and_empty_uploads() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(2));
        let out = p.handle(0.0, gcs(0), US, count(MAX_MISSION_ITEMS + 1), &mut ap);
        assert_eq!(acked(&out).0, MavMissionResult::MAV_MISSION_NO_SPACE);
        assert_eq!(ap.mission_items().len(), 2);
        let out = p.handle(0.0, gcs(0), US, count(0), &mut ap);
        assert_eq!(acked(&out).0, ACCEPTED);
        assert!(out.contains(&Output::MissionChanged));
        assert!(ap.mission_items().is_empty());
    }

    #[test]
    fn a_lost_final_ack_is_sent_again_for_the_resent_last_item() {
        let (mut p, mut ap) = vehicle();
        let m = mission(2);
        upload(&mut p, &mut ap, &m);
        let out = p.handle(1.0, gcs(0), US, item(m[1]), &mut ap);
        assert_eq!(acked(&out).0, ACCEPTED);
        // Not for another partner, not for another item, not after the memory ran out.
        assert!(p.handle(1.0, gcs(1), US, item(m[1]), &mut ap).is_empty());
        assert!(p.handle(1.0, gcs(0), US, item(m[0]), &mut ap).is_empty());
        let _ = p.tick(FINAL_ACK_MEMORY_S + 5.0);
        assert!(
            p.handle(FINAL_ACK_MEMORY_S + 5.0, gcs(0), US, item(m[1]), &mut ap)
                .is_empty()
        );
        assert_eq!(ap.mission_items(), &m[..]);
    }

    #[test]
    fn a_cancel_from_the_partner_ends_the_upload() {
        let (mut p, mut ap) = vehicle();
        let _ = p.handle(0.0, gcs(0), US, count(2), &mut ap);
        let cancel = Request::Ack {
            result: result::OPERATION_CANCELLED,
            mission_type: mission_type::MISSION,
        };
        let out = p.handle(0.0, gcs(0), US, cancel, &mut ap);
        assert!(replies(&out).is_empty());
        assert!(notices(&out)[0].contains("cancelled"));
        assert!(!p.uploading());
        assert!(p.tick(5.0).is_empty());
    }

    fn download(
        p: &mut MissionProtocol<u8>,
        ap: &mut Autopilot,
        route: u8,
    ) -> Vec<MISSION_ITEM_INT_DATA> {
        let list = Request::RequestList {
            mission_type: mission_type::MISSION,
        };
        let out = p.handle(0.0, gcs(route), US, list, ap);
        let [(_, MavMessage::MISSION_COUNT(c))] = &replies(&out)[..] else {
            panic!("{out:?}")
        };
        assert_eq!((c.target_system, c.target_component), (255, 190));
        assert_eq!(c.opaque_id, mission_id(ap.mission_items()));
        let items = (0..c.count)
            .map(|seq| {
                let req = Request::RequestItem {
                    seq,
                    mission_type: mission_type::MISSION,
                };
                let out = p.handle(0.0, gcs(route), US, req, ap);
                match &replies(&out)[..] {
                    [(_, MavMessage::MISSION_ITEM_INT(d))] => d.clone(),
                    other => panic!("{other:?}"),
                }
            })
            .collect();
        let done = Request::Ack {
            result: result::ACCEPTED,
            mission_type: mission_type::MISSION,
        };
        assert!(p.handle(0.0, gcs(route), US, done, ap).is_empty());
        items
    }

    #[test]
    fn download_returns_the_uploaded_items_with_current_marked() {
        let (mut p, mut ap) = vehicle();
        let m = mission(3);
        upload(&mut p, &mut ap, &m);
        ap.set_mission_current(1).unwrap();
        let got = download(&mut p, &mut ap, 0);
        assert_eq!(got.len(), 3);
        for (d, want) in got.iter().zip(&m) {
            assert_eq!(d.seq, want.seq);
            assert_eq!(d.command as u32 as u16, want.command);
            assert_eq!(d.frame as u32 as u8, want.frame);
            assert_eq!(
                (d.x, d.y, d.z, d.param1),
                (want.x, want.y, want.z, want.param1)
            );
            assert_eq!(d.current, u8::from(d.seq == 1));
            assert_eq!(d.mission_type, MavMissionType::MAV_MISSION_TYPE_MISSION);
        }
    }

    #[test]
    fn download_serves_a_snapshot_while_another_partner_uploads() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(2));
        let list = Request::RequestList {
            mission_type: mission_type::MISSION,
        };
        let _ = p.handle(0.0, gcs(1), US, list, &mut ap);
        // Partner 0 replaces the mission while partner 1 is downloading.
        let new: Vec<_> = (0..2).map(|i| takeoff(i, 12_000.0)).collect();
        upload(&mut p, &mut ap, &new);
        let req = Request::RequestItem {
            seq: 1,
            mission_type: mission_type::MISSION,
        };
        let out = p.handle(0.0, gcs(1), US, req, &mut ap);
        let [(1, MavMessage::MISSION_ITEM_INT(d))] = &replies(&out)[..] else {
            panic!("{out:?}")
        };
        assert_eq!(d.z, mission(2)[1].z, "the snapshot, not the new mission");
        assert_eq!(download(&mut p, &mut ap, 1)[1].z, 12_000.0);
    }

    #[test]
    fn requests_in_any_order_legacy_requests_and_bad_seqs() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(3));
        // MAVProxy asks for several items at once, without MISSION_REQUEST_LIST state.
        for seq in [2, 0, 1] {
            let req = Request::RequestItem {
                seq,
                mission_type: mission_type::MISSION,
            };
            let out = p.handle(0.0, gcs(0), US, req, &mut ap);
            assert!(
                matches!(&replies(&out)[..], [(_, MavMessage::MISSION_ITEM_INT(d))] if d.seq == seq)
            );
        }
        // The legacy MISSION_REQUEST is answered with MISSION_ITEM_INT too.
        #[allow(deprecated)]
        let legacy = MavMessage::MISSION_REQUEST(super::super::dialect::MISSION_REQUEST_DATA {
            seq: 1,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        let (to, req) = Request::from_message(&legacy).unwrap();
        let out = p.handle(0.0, gcs(0), to, req, &mut ap);
        assert!(matches!(&replies(&out)[..], [(_, MavMessage::MISSION_ITEM_INT(d))] if d.seq == 1));
        let req = Request::RequestItem {
            seq: 3,
            mission_type: mission_type::MISSION,
        };
        let out = p.handle(0.0, gcs(0), US, req, &mut ap);
        assert_eq!(
            acked(&out).0,
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
        );
    }

    #[test]
    fn rally_is_an_empty_download_and_a_refused_upload() {
        let (mut p, mut ap) = vehicle();
        let (t, e) = (mission_type::RALLY, MavMissionType::MAV_MISSION_TYPE_RALLY);
        let out = p.handle(
            0.0,
            gcs(0),
            US,
            Request::RequestList { mission_type: t },
            &mut ap,
        );
        let [(_, MavMessage::MISSION_COUNT(c))] = &replies(&out)[..] else {
            panic!("{out:?}")
        };
        assert_eq!((c.count, c.mission_type), (0, e));
        let up = Request::Count {
            count: 4,
            mission_type: t,
        };
        let out = p.handle(0.0, gcs(0), US, up, &mut ap);
        assert_eq!(acked(&out), (MavMissionResult::MAV_MISSION_UNSUPPORTED, e));
        assert!(!p.uploading());
        let empty = Request::Count {
            count: 0,
            mission_type: t,
        };
        assert_eq!(
            acked(&p.handle(0.0, gcs(0), US, empty, &mut ap)),
            (ACCEPTED, e)
        );
        let clear = Request::ClearAll { mission_type: t };
        assert_eq!(
            acked(&p.handle(0.0, gcs(0), US, clear, &mut ap)),
            (ACCEPTED, e)
        );
        assert!(ap.mission_items().is_empty());
    }

    /// A square inclusion polygon (4 vertices) and an exclusion circle, as fence items.
    fn fence_items() -> Vec<MissionItem> {
        use balloon_flight::fence::cmd as f;
        let mut v: Vec<MissionItem> = [(399, 1159), (399, 1161), (401, 1161), (401, 1159)]
            .iter()
            .enumerate()
            .map(|(i, &(la, lo))| MissionItem {
                seq: i as u16,
                frame: frame::GLOBAL,
                command: f::POLYGON_VERTEX_INCLUSION,
                autocontinue: true,
                param1: 4.0,
                x: la * 100_000,
                y: lo * 100_000,
                ..Default::default()
            })
            .collect();
        v.push(MissionItem {
            seq: 4,
            frame: frame::GLOBAL,
            command: f::CIRCLE_EXCLUSION,
            autocontinue: true,
            param1: 500.0,
            x: 400_000_000,
            y: 1_160_000_000,
            ..Default::default()
        });
        v
    }

    /// Uploads `items` as a fence from route 0; the outputs of the last item.
    fn upload_fence(
        p: &mut MissionProtocol<u8>,
        ap: &mut Autopilot,
        items: &[MissionItem],
    ) -> Vec<Out> {
        let t = mission_type::FENCE;
        let out = p.handle(
            0.0,
            gcs(0),
            US,
            Request::Count {
                count: items.len() as u16,
                mission_type: t,
            },
            ap,
        );
        let mut last = out;
        for (i, it) in items.iter().enumerate() {
            match replies(&last).as_slice() {
                [(0, MavMessage::MISSION_REQUEST_INT(d))] => {
                    assert_eq!(
                        (d.seq, d.mission_type),
                        (i as u16, MavMissionType::MAV_MISSION_TYPE_FENCE)
                    );
                }
                other => panic!("item {i}: {other:?}"),
            }
            last = p.handle(
                0.01 * i as f64,
                gcs(0),
                US,
                Request::Item {
                    item: *it,
                    mission_type: t,
                },
                ap,
            );
        }
        last
    }

    #[test]
    fn a_fence_uploads_downloads_and_clears_with_the_same_state_machine() {
        let (mut p, mut ap) = vehicle();
        ap.set_mission(mission(2)).unwrap();
        let fence = fence_items();
        let out = upload_fence(&mut p, &mut ap, &fence);
        let e = MavMissionType::MAV_MISSION_TYPE_FENCE;
        let changed = out.iter().position(|o| *o == Output::FenceChanged).unwrap();
        let acked_at = out
            .iter()
            .position(|o| {
                matches!(
                    o,
                    Output::Reply {
                        message: MavMessage::MISSION_ACK(_),
                        ..
                    }
                )
            })
            .unwrap();
        assert!(changed < acked_at, "stored before it is acknowledged");
        assert!(!out.contains(&Output::MissionChanged));
        assert_eq!(ap.fence_items(), &fence[..]);
        assert_eq!(ap.fence().zones.len(), 2);
        assert_eq!(
            ap.mission_items(),
            &mission(2)[..],
            "the mission is untouched"
        );
        // Download: MISSION_COUNT then each item as MISSION_ITEM_INT of type FENCE.
        let out = p.handle(
            0.0,
            gcs(0),
            US,
            Request::RequestList {
                mission_type: mission_type::FENCE,
            },
            &mut ap,
        );
        let [(_, MavMessage::MISSION_COUNT(c))] = &replies(&out)[..] else {
            panic!("{out:?}")
        };
        assert_eq!((c.count, c.mission_type), (5, e));
        assert_eq!(c.opaque_id, mission_id(&fence));
        for (i, want) in fence.iter().enumerate() {
            let out = p.handle(
                0.0,
                gcs(0),
                US,
                Request::RequestItem {
                    seq: i as u16,
                    mission_type: mission_type::FENCE,
                },
                &mut ap,
            );
            let [(_, MavMessage::MISSION_ITEM_INT(d))] = &replies(&out)[..] else {
                panic!("{out:?}")
            };
            assert_eq!(d.mission_type, e);
            assert_eq!(d.current, 0, "a fence has no current item");
            assert_eq!(
                (d.command as u16, d.param1, d.x, d.y),
                (want.command, want.param1, want.x, want.y)
            );
        }
        // Clear the fence only; then ALL clears the mission as well.
        let out = p.handle(
            0.0,
            gcs(0),
            US,
            Request::ClearAll {
                mission_type: mission_type::FENCE,
            },
            &mut ap,
        );
        assert_eq!(acked(&out), (ACCEPTED, e));
        assert!(out.contains(&Output::FenceChanged) && !out.contains(&Output::MissionChanged));
        assert!(ap.fence_items().is_empty() && !ap.mission_items().is_empty());
        upload_fence(&mut p, &mut ap, &fence);
        let out = p.handle(
            0.0,
            gcs(0),
            US,
            Request::ClearAll {
                mission_type: mission_type::ALL,
            },
            &mut ap,
        );
        assert!(out.contains(&Output::FenceChanged) && out.contains(&Output::MissionChanged));
        assert!(ap.fence_items().is_empty() && ap.mission_items().is_empty());
    }

    #[test]
    fn bad_fence_items_are_refused_with_their_code_and_the_old_fence_stays() {
        use MavMissionResult as M;
        let (mut p, mut ap) = vehicle();
        let fence = fence_items();
        upload_fence(&mut p, &mut ap, &fence);
        let e = MavMissionType::MAV_MISSION_TYPE_FENCE;
        let cases: Vec<(Vec<MissionItem>, M)> = vec![
            // A radius of 0 (checked as the item arrives).
            (
                vec![MissionItem {
                    seq: 0,
                    param1: 0.0,
                    ..fence[4]
                }],
                M::MAV_MISSION_INVALID_PARAM1,
            ),
            // A return point.
            (
                vec![MissionItem {
                    seq: 0,
                    command: 5000,
                    ..fence[4]
                }],
                M::MAV_MISSION_UNSUPPORTED,
            ),
            // A polygon of 4 with only 3 vertices sent: found once the list is complete.
            (fence[..3].to_vec(), M::MAV_MISSION_INVALID_SEQUENCE),
            // A latitude beyond the pole.
            (
                vec![MissionItem {
                    seq: 0,
                    x: 910_000_000,
                    ..fence[4]
                }],
                M::MAV_MISSION_INVALID_PARAM5_X,
            ),
        ];
        for (items, code) in cases {
            let out = upload_fence(&mut p, &mut ap, &items);
            assert_eq!(acked(&out), (code, e), "{items:?}");
            assert!(
                notices(&out)
                    .iter()
                    .any(|n| n.starts_with("fence upload refused: fence item")),
                "{:?}",
                notices(&out)
            );
            assert!(!out.contains(&Output::FenceChanged));
            assert_eq!(ap.fence_items(), &fence[..], "the old fence stays");
            assert!(!p.uploading());
        }
    }

    /// Index of the first MissionChanged and of the first accepting MISSION_ACK in `out`.
    fn store_and_ack_positions(out: &[Out]) -> (usize, usize) {
        let stored = out
            .iter()
            .position(|o| *o == Output::MissionChanged)
            .expect("MissionChanged");
        let acked = out
            .iter()
            .position(|o| {
                matches!(o, Output::Reply { message: MavMessage::MISSION_ACK(a), .. }
                    if a.mavtype == ACCEPTED)
            })
            .expect("ACCEPTED");
        (stored, acked)
    }

    #[test]
    fn the_mission_is_stored_before_it_is_acknowledged() {
        let (mut p, mut ap) = vehicle();
        // A complete upload, an empty upload (MISSION_COUNT 0) and a clear: each accepted
        // change asks for the store write before the ack that accepts it.
        let (stored, acked) = store_and_ack_positions(&upload(&mut p, &mut ap, &mission(2)));
        assert!(stored < acked, "upload: store {stored}, ack {acked}");
        let (stored, acked) = store_and_ack_positions(&upload(&mut p, &mut ap, &[]));
        assert!(stored < acked, "empty upload: store {stored}, ack {acked}");
        upload(&mut p, &mut ap, &mission(2));
        let clear = Request::ClearAll {
            mission_type: mission_type::MISSION,
        };
        let (stored, acked) = store_and_ack_positions(&p.handle(0.0, gcs(0), US, clear, &mut ap));
        assert!(stored < acked, "clear: store {stored}, ack {acked}");
    }

    #[test]
    fn another_partners_clear_or_set_current_is_denied_during_an_upload() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(2));
        let m = mission(3);
        let _ = p.handle(1.0, gcs(0), US, count(3), &mut ap);
        let _ = p.handle(1.0, gcs(0), US, item(m[0]), &mut ap);
        let clear = Request::ClearAll {
            mission_type: mission_type::MISSION,
        };
        // B's clear: denied with a notice, nothing changed, A's upload goes on.
        let out = p.handle(1.1, gcs(1), US, clear.clone(), &mut ap);
        let [(1, MavMessage::MISSION_ACK(a))] = &replies(&out)[..] else {
            panic!("{out:?}")
        };
        assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_DENIED);
        assert!(!out.contains(&Output::MissionChanged));
        assert!(notices(&out)[0].contains("in progress"), "{out:?}");
        assert_eq!(ap.mission_items(), &mission(2)[..]);
        assert!(p.uploading());
        // B's MISSION_SET_CURRENT and DO_SET_MISSION_CURRENT: refused, current unchanged.
        let out = p.handle(1.1, gcs(1), US, Request::SetCurrent { seq: 1 }, &mut ap);
        assert!(!out.contains(&Output::MissionCurrent));
        assert!(notices(&out)[0].contains("in progress"), "{out:?}");
        let (r, out) = p.set_current_command(&gcs(1), 1.0, 0.0, &mut ap);
        assert_eq!(r, MavResult::MAV_RESULT_DENIED);
        assert!(notices(&out)[0].contains("in progress"), "{out:?}");
        assert_eq!(ap.mission_current(), 0);
        // A completes undisturbed.
        assert_eq!(
            requested(&p.handle(1.2, gcs(0), US, item(m[1]), &mut ap), 0),
            2
        );
        let out = p.handle(1.3, gcs(0), US, item(m[2]), &mut ap);
        assert_eq!(acked(&out).0, ACCEPTED);
        assert_eq!(ap.mission_items(), &m[..]);
        // Afterwards B may clear.
        let out = p.handle(1.4, gcs(1), US, clear, &mut ap);
        assert_eq!(acked(&out).0, ACCEPTED);
        assert!(ap.mission_items().is_empty());
    }

    #[test]
    fn another_partners_clear_is_accepted_once_the_upload_timed_out() {
        let (mut p, mut ap) = vehicle();
        let _ = p.handle(0.0, gcs(0), US, count(2), &mut ap);
        let mut now = 0.0;
        while p.uploading() {
            now += ITEM_TIMEOUT_S;
            let _ = p.tick(now);
        }
        let clear = Request::ClearAll {
            mission_type: mission_type::MISSION,
        };
        assert_eq!(
            acked(&p.handle(now, gcs(1), US, clear, &mut ap)).0,
            ACCEPTED
        );
    }

    #[test]
    fn the_uploading_partners_own_clear_cancels_its_upload() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(2));
        let _ = p.handle(1.0, gcs(0), US, count(3), &mut ap);
        let clear = Request::ClearAll {
            mission_type: mission_type::MISSION,
        };
        let out = p.handle(1.1, gcs(0), US, clear, &mut ap);
        assert_eq!(acked(&out).0, ACCEPTED);
        assert!(!p.uploading());
        assert!(ap.mission_items().is_empty());
    }

    #[test]
    fn clear_all_clears_the_mission() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(2));
        let clear = Request::ClearAll {
            mission_type: mission_type::MISSION,
        };
        let out = p.handle(0.0, gcs(0), US, clear, &mut ap);
        assert_eq!(acked(&out).0, ACCEPTED);
        assert!(out.contains(&Output::MissionChanged));
        assert!(ap.mission_items().is_empty());
    }

    #[test]
    fn set_current_by_message_and_by_command() {
        let (mut p, mut ap) = vehicle();
        upload(&mut p, &mut ap, &mission(3));
        let out = p.handle(0.0, gcs(0), US, Request::SetCurrent { seq: 2 }, &mut ap);
        assert_eq!(out, vec![Output::MissionCurrent]);
        assert_eq!(ap.mission_current(), 2);
        let out = p.handle(0.0, gcs(0), US, Request::SetCurrent { seq: 3 }, &mut ap);
        assert!(notices(&out)[0].contains("refused"));
        assert_eq!(ap.mission_current(), 2);
        let (r, out) = p.set_current_command(&gcs(0), 1.0, 0.0, &mut ap);
        assert_eq!(
            (r, out),
            (MavResult::MAV_RESULT_ACCEPTED, vec![Output::MissionCurrent])
        );
        assert_eq!(ap.mission_current(), 1);
        let (r, _) = p.set_current_command(&gcs(0), -1.0, 1.0, &mut ap);
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(ap.mission_current(), 1);
        for bad in [3.0, 1.5, -2.0, f32::INFINITY] {
            assert_eq!(
                p.set_current_command(&gcs(0), bad, 0.0, &mut ap).0,
                MavResult::MAV_RESULT_FAILED
            );
        }
        assert_eq!(ap.mission_current(), 1);
    }

    #[test]
    fn requests_for_another_vehicle_are_ignored() {
        let (mut p, mut ap) = vehicle();
        for to in [
            Target {
                system_id: 2,
                component_id: 1,
            },
            Target {
                system_id: 1,
                component_id: 100,
            },
        ] {
            assert!(p.handle(0.0, gcs(0), to, count(2), &mut ap).is_empty());
        }
        for to in [
            Target {
                system_id: 0,
                component_id: 0,
            },
            Target {
                system_id: 1,
                component_id: COMP_ID_MISSIONPLANNER,
            },
        ] {
            assert_eq!(
                requested(&p.handle(0.0, gcs(0), to, count(2), &mut ap), 0),
                0
            );
        }
    }

    #[test]
    fn partial_lists_are_unsupported() {
        let (mut p, mut ap) = vehicle();
        let out = p.handle(
            0.0,
            gcs(0),
            US,
            Request::Partial {
                mission_type: mission_type::MISSION,
            },
            &mut ap,
        );
        assert_eq!(acked(&out).0, MavMissionResult::MAV_MISSION_UNSUPPORTED);
    }

    #[test]
    fn raw_items_with_unknown_commands_are_refused_as_unsupported() {
        let (mut p, mut ap) = vehicle();
        let raw = RawMissionItem {
            target_system: 1,
            target_component: 1,
            seq: 0,
            frame: 0,
            command: 60_000,
            current: 1,
            autocontinue: 1,
            params: [0.0; 4],
            position: RawPosition::Int { x: 0, y: 0 },
            z: 100.0,
            mission_type: 0,
            rejected: crate::mav::codec::RejectedEnum {
                enum_type: "MavCmd",
                value: 60_000,
            },
        };
        let _ = p.handle(0.0, gcs(0), US, count(1), &mut ap);
        let (to, req) = Request::from_raw_item(&raw);
        let out = p.handle(0.0, gcs(0), to, req, &mut ap);
        assert_eq!(acked(&out).0, MavMissionResult::MAV_MISSION_UNSUPPORTED);
    }

    #[test]
    fn legacy_float_positions_become_deg_e7_for_positions_only() {
        // f32 degrees carry ~7 significant digits: the legacy message's own limit.
        assert_eq!(float_position(cmd::NAV_WAYPOINT, 0, 47.5), 475_000_000);
        assert_eq!(float_position(cmd::NAV_WAYPOINT, 3, -8.5), -85_000_000);
        assert_eq!(float_position(cmd::DO_JUMP, 0, 3.0), 3);
        assert_eq!(float_position(cmd::NAV_WAYPOINT, 2, 3.0), 3);
        assert_eq!(float_position(cmd::NAV_WAYPOINT, 0, f32::NAN), i32::MAX);
    }

    #[test]
    fn mission_id_is_zero_only_without_a_mission_and_follows_every_field() {
        assert_eq!(mission_id(&[]), 0);
        let a = mission(3);
        let mut b = a.clone();
        b[2].param1 += 1.0;
        assert_ne!(mission_id(&a), 0);
        assert_eq!(mission_id(&a), mission_id(&a.clone()));
        assert_ne!(mission_id(&a), mission_id(&b));
    }
}
