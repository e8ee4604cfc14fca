"""Pydantic schema families of the JSON API: ``<Thing>Public`` (what the API returns), ``<Thing>Create`` (a
POST body), ``<Thing>Update`` (a PATCH body: every field optional), and ``Page[<Thing>Public]`` for lists."""

from __future__ import annotations

import json
from datetime import date, datetime
from typing import Annotated, Any, Generic, Literal, TypeVar

import annotated_types
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, StrictBool

from throwlab.jobs.metrics import METRIC_COLUMNS
from throwlab.services.passwords import MAX_CHARS as MAX_PASSWORD_CHARS
from throwlab.services.passwords import MAX_LOGIN_CHARS
from throwlab.services.passwords import MIN_CHARS as MIN_PASSWORD_CHARS
from throwlab.settings import TOKEN_DAYS_LIMIT

Role = Literal["admin", "coach", "staff", "player"]
Handedness = Literal["right", "left"]
T = TypeVar("T")

MAX_PAGE = 500
#: Every integer the API takes (ids, offsets, counts) is a ``SafeInt``: within ±(2^53 − 1), the range every JSON
#: client holds exactly (I-JSON, RFC 7493) and well inside SQLite's 64-bit INTEGER, whose driver raises
#: OverflowError (a 500) from 2^63 on. Beyond it: 422. (2^53 − 1 is also exact as the float the OpenAPI
#: document publishes as ``maximum``.)
SAFE_INT_MAX = 2**53 - 1
SafeInt = Annotated[int, annotated_types.Interval(ge=-SAFE_INT_MAX, le=SAFE_INT_MAX)]


def _iso_date(value: Any) -> Any:
    if isinstance(value, date) or (isinstance(value, str) and len(value) == 10 and value[4] == value[7] == "-"):
        return value
    raise ValueError("a date is written YYYY-MM-DD")


#: A calendar date as the OpenAPI document declares it (``format: date``): ``YYYY-MM-DD`` only — not a number
#: (pydantic's lax mode read ``0`` as 1970-01-01, which the fuzzer's negative_data_rejection flagged).
IsoDate = Annotated[date, BeforeValidator(_iso_date)]


class Page(BaseModel, Generic[T]):
    """One page of a list: ``items``, the ``total`` matching the filters, and the ``limit``/``offset`` used."""

    items: list[T]
    total: int
    limit: int
    offset: int


def _row(row: Any) -> dict:
    return dict(row) if not isinstance(row, dict) else row


# ------------------------------------------------------------------------------------------------- auth


class LoginRequest(BaseModel):
    email: str = Field(max_length=320)
    password: str = Field(max_length=MAX_LOGIN_CHARS)


class UserPublic(BaseModel):
    id: int
    email: str
    name: str
    role: Role
    active: bool
    created_at: str


class LoginResponse(BaseModel):
    user: UserPublic
    csrf_token: str = Field(description="send it as X-CSRF-Token with every POST/PUT/PATCH/DELETE that uses the "
                                        "session cookie (also in the throwlab_csrf cookie)")


class TokenCreate(BaseModel):
    name: str = Field(min_length=1, max_length=100)
    expires_days: float | None = Field(None, gt=0, le=TOKEN_DAYS_LIMIT, allow_inf_nan=False,
                                       description="the token's lifetime in days; null or absent: the server's "
                                                   "default (THROWLAB_TOKEN_DAYS, 90). At most "
                                                   "THROWLAB_TOKEN_MAX_DAYS (365; never more than 3650): "
                                                   "every token expires")


class TokenPublic(BaseModel):
    id: int
    name: str
    created_at: str
    expires_epoch: float | None = Field(description="when it stops working, Unix time (s); null only for a token "
                                                    "from before expiry existed")
    last_used_at: str | None
    revoked_at: str | None
    revoked_reason: Literal["revoked", "password changed", "password reset", "deactivated"] | None = Field(
        description="why it stopped working before its expiry")

    @classmethod
    def of(cls, row: Any) -> "TokenPublic":
        return cls(**{k: row[k] for k in cls.model_fields})


class TokenCreated(TokenPublic):
    token: str = Field(description="the bearer token; shown only now")


# ------------------------------------------------------------------------------------------------ users


_NEW_PASSWORD = (f"{MIN_PASSWORD_CHARS} to {MAX_PASSWORD_CHARS} characters, not a common password, not the "
                 f"account's email or name (docs/api_errors.md)")


class UserCreate(BaseModel):
    email: str = Field(max_length=320)
    name: str = Field("", max_length=200)
    role: Role
    password: str = Field(max_length=MAX_PASSWORD_CHARS, description=_NEW_PASSWORD)


class UserUpdate(BaseModel):
    name: str | None = Field(None, max_length=200)
    role: Role | None = None
    active: bool | None = None
    password: str | None = Field(None, max_length=MAX_PASSWORD_CHARS,
                                 description=_NEW_PASSWORD + "; revokes the user's tokens and logins")


class PasswordChange(BaseModel):
    current_password: str = Field(max_length=MAX_LOGIN_CHARS)
    new_password: str = Field(max_length=MAX_PASSWORD_CHARS, description=_NEW_PASSWORD)


# ------------------------------------------------------------------------------------------------ teams


#: a flag rule's threshold: a JSON number (not a boolean or a string), at most 1000 (N·m or %)
RuleNumber = Annotated[float, Field(strict=True, le=1000.0)]


class FlagRules(BaseModel):
    varus_limit_nm: RuleNumber | None = Field(None, description="flag throws whose peak elbow varus torque exceeds "
                                                                "this (N·m); null: rule off")
    varus_baseline_pct: RuleNumber | None = Field(15.0, description="flag throws this many percent above the "
                                                                    "athlete's baseline; null: rule off")
    baseline_min_throws: SafeInt = Field(10, ge=1, description="earlier throws needed before the baseline counts")
    baseline_window: SafeInt = Field(50, ge=1, description="the baseline is the median of this many earlier throws")


class TeamCreate(FlagRules):
    name: str = Field(min_length=1, max_length=200)


class TeamUpdate(BaseModel):
    name: str | None = Field(None, min_length=1, max_length=200)
    varus_limit_nm: RuleNumber | None = None
    varus_baseline_pct: RuleNumber | None = None
    baseline_min_throws: SafeInt | None = Field(None, ge=1)
    baseline_window: SafeInt | None = Field(None, ge=1)


class TeamPublic(FlagRules):
    id: int
    name: str
    created_at: str

    @classmethod
    def of(cls, row: Any) -> "TeamPublic":
        return cls(**{k: row[k] for k in cls.model_fields})


# --------------------------------------------------------------------------------------------- athletes


Sex = Literal["male", "female", "unspecified"]
BodyTable = Literal["de_leva_1996", "dempster_winter", "seed_table8"]
_HEIGHT = "body height, m (1.0–2.5; null: not measured, the body table's sample stature is assumed)"
_SEX = "the body table's sex (unspecified: the mean of its male and female values)"
_TABLE = ("the published body table the missing segment values are estimated from: de_leva_1996 (de Leva 1996, "
          "the default), dempster_winter (Dempster via Winter) or seed_table8")


class SegmentBody(BaseModel):
    """One segment in session.json's units (all optional; missing values are estimated from the body table)."""

    model_config = ConfigDict(extra="forbid")
    length_m: float | None = None
    mass_kg: float | None = None
    com_from_proximal_m: float | None = None
    inertia_com_kgm2: list[float] | None = None
    sensor_position_m: list[float] | None = None


class AthleteCreate(BaseModel):
    team_id: SafeInt
    name: str = Field(min_length=1, max_length=200)
    handedness: Handedness = "right"
    body_mass_kg: float | None = None
    height_m: float | None = Field(None, description=_HEIGHT)
    sex: Sex | None = Field(None, description=_SEX)
    body_table: BodyTable | None = Field(None, description=_TABLE)
    upper_arm: SegmentBody | None = None
    forearm: SegmentBody | None = None
    user_id: SafeInt | None = Field(None, description="the linked player account (admin only)")

    def body(self) -> dict:
        out: dict = {"handedness": self.handedness, "body_mass_kg": self.body_mass_kg, "height_m": self.height_m,
                     "sex": self.sex, "body_table": self.body_table}
        for seg in ("upper_arm", "forearm"):
            v = getattr(self, seg)
            if v is not None:
                out[seg] = v.model_dump(exclude_none=True)
        return {k: v for k, v in out.items() if v is not None}


class AthleteUpdate(BaseModel):
    name: str | None = Field(None, min_length=1, max_length=200)
    team_id: SafeInt | None = None
    handedness: Handedness | None = None
    body_mass_kg: float | None = None
    height_m: float | None = Field(None, description=_HEIGHT + "; null clears a measured height")
    sex: Sex | None = Field(None, description=_SEX + "; null: unspecified")
    body_table: BodyTable | None = Field(None, description=_TABLE + "; null: the default")
    upper_arm: SegmentBody | None = None
    forearm: SegmentBody | None = None
    user_id: SafeInt | None = None

    def changes(self) -> dict:
        sent = self.model_fields_set
        out: dict = {k: getattr(self, k) for k in ("name", "team_id") if k in sent}
        if "user_id" in sent:
            out["user_id"] = self.user_id
        body: dict = {}
        for k in ("handedness", "body_mass_kg"):
            if k in sent and getattr(self, k) is not None:
                body[k] = getattr(self, k)
        for k in ("height_m", "sex", "body_table"):  # null: back to the estimate / the default
            if k in sent:
                body[k] = getattr(self, k)
        for seg in ("upper_arm", "forearm"):
            if seg in sent and getattr(self, seg) is not None:
                body[seg] = getattr(self, seg).model_dump(exclude_none=True)
        if body:
            out["body"] = body
        return out


class AthletePublic(BaseModel):
    id: int
    team_id: int
    user_id: int | None
    name: str
    handedness: Handedness
    body_mass_kg: float
    height_m: float | None = Field(description="the measured height, m (null: not measured)")
    sex: Literal["male", "female"] | None = Field(description="null: unspecified")
    body: dict = Field(description="session.json's \"athlete\" object with every value explicit; \"estimated\" "
                                   "lists the values estimated from the body table (\"body_table\")")
    created_at: str

    @classmethod
    def of(cls, row: Any) -> "AthletePublic":
        r = _row(row)
        return cls(**{k: r[k] for k in cls.model_fields if k != "body"}, body=json.loads(r["body_json"]))


# ---------------------------------------------------------------------------------------------- sensors


class SensorCreate(BaseModel):
    team_id: SafeInt
    serial: str = Field(min_length=1, max_length=100)
    model: str = ""


class SensorPublic(BaseModel):
    id: int
    team_id: int
    serial: str
    model: str
    created_at: str
    calibration_id: int | None = Field(None, description="the current (newest) calibration")

    @classmethod
    def of(cls, row: Any) -> "SensorPublic":
        return cls(**{k: row[k] for k in cls.model_fields})


class CalibrationPublic(BaseModel):
    id: int
    sensor_id: int
    calibration: dict
    sha256: str
    created_at: str
    created_by: int | None

    @classmethod
    def of(cls, row: Any) -> "CalibrationPublic":
        return cls(id=row["id"], sensor_id=row["sensor_id"], calibration=json.loads(row["calibration_json"]),
                   sha256=row["sha256"], created_at=row["created_at"], created_by=row["created_by"])


class SetupCreate(BaseModel):
    athlete_id: SafeInt
    date: IsoDate
    upper_arm_sensor_id: SafeInt | None = None
    forearm_sensor_id: SafeInt | None = None
    placement: dict = Field(default_factory=dict, description="free-form: where and how the sensors sat")


class SetupPublic(BaseModel):
    id: int
    athlete_id: int
    date: str
    upper_arm_sensor_id: int | None
    forearm_sensor_id: int | None
    placement: dict
    alignment: dict | None = Field(description="R_seg_imu per segment, from the first analysed session using it")
    created_at: str

    @classmethod
    def of(cls, row: Any) -> "SetupPublic":
        return cls(id=row["id"], athlete_id=row["athlete_id"], date=row["date"],
                   upper_arm_sensor_id=row["upper_arm_sensor_id"], forearm_sensor_id=row["forearm_sensor_id"],
                   placement=json.loads(row["placement_json"] or "{}"),
                   alignment=json.loads(row["alignment_json"]) if row["alignment_json"] else None,
                   created_at=row["created_at"])


# --------------------------------------------------------------------------------------- sessions, jobs

JobStatus = Literal["queued", "running", "done", "failed"]
SessionStatus = Literal["live", "queued", "analysing", "analysed", "failed"]


class JobPublic(BaseModel):
    id: int
    kind: str
    session_id: int
    status: JobStatus
    stage: str
    progress: float = Field(description="0–1")
    percent: int
    attempts: int
    max_attempts: int
    error: str | None
    created_at: str
    started_at: str | None
    finished_at: str | None
    updated_at: str

    @classmethod
    def of(cls, row: Any) -> "JobPublic":
        r = _row(row)
        return cls(**{k: r[k] for k in cls.model_fields if k != "percent"}, percent=int(round(100 * r["progress"])))


class SessionFilePublic(BaseModel):
    name: str
    sha256: str
    size: int


class SessionPublic(BaseModel):
    id: int
    athlete_id: int
    athlete_name: str
    setup_id: int | None
    recorded_at: str
    source: str
    notes: str
    digest: str
    status: SessionStatus
    n_throws: int
    job_id: int | None = Field(description="the newest analysis job")
    upload_warnings: list[str]
    analysis_version: str | None
    analysed_at: str | None
    created_at: str

    @classmethod
    def of(cls, row: Any) -> "SessionPublic":
        r = _row(row)
        return cls(**{k: r[k] for k in cls.model_fields if k != "upload_warnings"},
                   upload_warnings=json.loads(r["upload_warnings"] or "[]"))


class SessionDetail(SessionPublic):
    files: list[SessionFilePublic]
    analysis: dict | None = Field(description="the session part of the output contract (alignment, still "
                                              "windows, warnings; the throws are under /throws)")


class UploadResult(BaseModel):
    session: SessionPublic
    job: JobPublic


# ------------------------------------------------------------------------------------------------ throws

SortField = Literal[tuple([s for f in ("recorded_at", *METRIC_COLUMNS) for s in (f, "-" + f)])]  # type: ignore


class ThrowQuery(BaseModel):
    """Filters, sort and page of ``GET /throws``; metric bounds are inclusive."""

    model_config = ConfigDict(extra="forbid")
    athlete_id: list[SafeInt] = Field(default_factory=list, description="repeat for several athletes")
    team_id: SafeInt | None = None
    session_id: SafeInt | None = None
    date_from: IsoDate | None = Field(None, description="recorded on or after (UTC date)")
    date_to: IsoDate | None = Field(None, description="recorded on or before (UTC date)")
    quality: list[Literal["ok", "warn", "bad"]] = Field(default_factory=list)
    flagged: bool | None = Field(None, description="true: only throws with an open flag; false: only without")
    min_peak_elbow_varus_torque_nm: float | None = None
    max_peak_elbow_varus_torque_nm: float | None = None
    min_peak_shoulder_ir_torque_nm: float | None = None
    max_peak_shoulder_ir_torque_nm: float | None = None
    min_peak_ir_velocity_dps: float | None = None
    max_peak_ir_velocity_dps: float | None = None
    min_peak_elbow_extension_dps: float | None = None
    max_peak_elbow_extension_dps: float | None = None
    min_peak_pronation_dps: float | None = None
    max_peak_pronation_dps: float | None = None
    min_peak_elbow_force_n: float | None = None
    max_peak_elbow_force_n: float | None = None
    min_peak_forearm_speed_dps: float | None = None
    max_peak_forearm_speed_dps: float | None = None
    min_arm_slot_deg: float | None = None
    max_arm_slot_deg: float | None = None
    sort: SortField = Field("-recorded_at", description="a field, '-' first for descending")
    limit: int = Field(50, ge=1, le=MAX_PAGE)
    offset: SafeInt = Field(0, ge=0)

    def bounds(self) -> tuple[dict[str, float], dict[str, float]]:
        lo = {c: getattr(self, f"min_{c}") for c in METRIC_COLUMNS if getattr(self, f"min_{c}") is not None}
        hi = {c: getattr(self, f"max_{c}") for c in METRIC_COLUMNS if getattr(self, f"max_{c}") is not None}
        return lo, hi


class ThrowPublic(BaseModel):
    """One throw's metrics (the columns the list filters and sorts on)."""

    id: int
    session_id: int
    athlete_id: int
    athlete_name: str
    team_id: int
    recorded_at: str
    index: int
    start_s: float
    end_s: float
    release_s: float | None
    peak_elbow_varus_torque_nm: float | None
    peak_shoulder_ir_torque_nm: float | None
    peak_ir_velocity_dps: float | None
    peak_elbow_extension_dps: float | None
    peak_pronation_dps: float | None
    peak_elbow_force_n: float | None
    peak_forearm_speed_dps: float | None
    arm_slot_deg: float | None = Field(description="forearm above horizontal at release, frontal plane, degrees")
    quality: Literal["ok", "warn", "bad"]
    flagged: bool = Field(description="has an open (unresolved) flag")
    analysis_version: str

    @classmethod
    def of(cls, row: Any) -> "ThrowPublic":
        r = _row(row)
        return cls(**{k: r[k] for k in cls.model_fields if k not in ("index", "flagged")}, index=r["idx"],
                   flagged=bool(r["flagged"]))


class FlagPublic(BaseModel):
    id: int
    throw_id: int | None
    session_id: int
    athlete_id: int
    source: Literal["rule", "manual"]
    rule: str | None
    reason: str
    value: float | None
    threshold: float | None
    created_by: int | None
    created_at: str
    resolved_at: str | None
    resolved_by: int | None
    resolution_note: str | None

    @classmethod
    def of(cls, row: Any) -> "FlagPublic":
        return cls(**{k: row[k] for k in cls.model_fields})


class ThrowDetail(BaseModel):
    """A throw: its metrics, its flags and the full result in the output contract (docs/output_contract.md)."""

    throw: ThrowPublic
    flags: list[FlagPublic]
    result: dict


class FlagCreate(BaseModel):
    throw_id: SafeInt
    note: str = Field(min_length=1, max_length=2000)


class FlagUpdate(BaseModel):
    resolved: StrictBool
    note: str | None = Field(None, max_length=2000)


class Message(BaseModel):
    detail: str


class FieldError(BaseModel):
    """One problem with one field of a request (a 422's ``errors``)."""

    loc: list[str | int] = Field(description="where: \"body\", \"query\", \"path\", \"header\" or \"cookie\", "
                                             "then the field's name (and index, for a list)")
    msg: str = Field(description="what is wrong, in words")
    type: str = Field(description="a stable code for the kind of problem (pydantic's error type)")


class ErrorBody(BaseModel):
    """Every error answer of the API (4xx, 5xx), in one shape (docs/api_errors.md)."""

    model_config = ConfigDict(extra="allow", json_schema_extra={"additionalProperties": True})
    detail: str = Field(description="what went wrong, for people")
    errors: list[FieldError] | None = Field(None, description="a 422 for a request that does not fit this schema: "
                                                              "each field's problem")


# ------------------------------------------------------------------------------------------------- live


class LiveCreate(BaseModel):
    """A new live session (docs/live_api.md)."""

    model_config = ConfigDict(extra="forbid")
    athlete_id: SafeInt | None = Field(None, description="whose session (a player: defaults to themselves)")
    setup_id: SafeInt | None = Field(None, description="a sensor setup of the same day (its sensors' calibrations "
                                                   "are applied; its alignment is reused when the stream has no "
                                                   "alignment trial)")
    recorded_at: datetime | None = Field(None, description="when the recording starts (default: now); send it with "
                                                           "your UTC offset: its calendar day is the setup's day")
    notes: str = Field("", max_length=10_000)
    ball_mass_kg: float = Field(0.145, ge=0.0, le=1.0, description="a ball at the hand until release, kg: a "
                                                                   "baseball 0.145 (the default), a softball 0.19; "
                                                                   "0 = no ball")


class MalformedExample(BaseModel):
    line_no: int = Field(description="line number in the stream (every line counts)")
    reason: str
    message: str
    excerpt: str = Field(description="the line's first 48 bytes")


class LiveStats(BaseModel):
    """What arrived (docs/live_protocol.md: lines = lines_ok + comments + blank + malformed)."""

    received_bytes: int = Field(description="bytes of the raw stream file stored durably (fsynced), the "
                                            "server's device-disconnected marker lines included")
    lines: int
    lines_ok: int
    comments: int
    blank: int
    malformed: dict[str, int] = Field(description="rejected lines by reason (only reasons that occurred)")
    examples: list[MalformedExample] = Field(description="the first 5 rejected lines of each reason, in order")
    lost_samples: int = Field(description="samples missing by sequence-number gaps, both sensors")
    seq_resets: int = 0
    clock_restarts: int
    samples: dict[str, int] = Field(description="accepted samples per sensor")
    t_last_s: float | None = Field(description="the newest sample's time on the device clock, s")


LiveState = Literal["waiting", "streaming", "idle", "ended"]


class LiveSession(BaseModel):
    """A live session as it records (docs/live_api.md)."""

    session: SessionPublic
    state: LiveState = Field(description="waiting: no byte yet; streaming: a source is attached; idle: the "
                                         "source went away (resume or end it); ended")
    source: str | None = Field(description="null, \"websocket\" or \"serial:<port>\"")
    device: Literal["connected", "disconnected", "reconnecting"] | None
    device_detail: str | None = Field(None, description="why the device disconnected")
    analysis: str = Field(description="the online analysis' state, for people")
    throws: int = Field(description="throws stored so far")
    last_error: str | None
    alignment: dict | None = Field(None, description="the output contract's alignment object once the alignment "
                                                     "trial (or the setup's) is known")
    ball_mass_kg: float = Field(description="the ball mass the session is analysed with, kg (held until release: "
                                            "the peak of upper-arm internal rotation)")
    stats: LiveStats


class LiveList(BaseModel):
    items: list[LiveSession]


class LiveEnded(BaseModel):
    session: SessionPublic
    job: JobPublic


class SerialPort(BaseModel):
    device: str
    description: str
    hwid: str


class SerialStart(BaseModel):
    model_config = ConfigDict(extra="forbid")
    port: str = Field(min_length=1, max_length=4096, description="a serial device of the server's machine, e.g. "
                                                                 "/dev/ttyUSB0 or /dev/serial/by-id/…")
    baudrate: int = Field(921600, ge=50, le=20_000_000, description="for UARTs; USB CDC devices ignore it")
