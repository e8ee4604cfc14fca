"""Sensors and their calibrations; sensor setups (an athlete's placement for a day)."""

from __future__ import annotations

from fastapi import APIRouter, Body, status

from throwlab.services import sensors as svc

from ..deps import DbDep, PageDep, ScopeDep
from ..schemas import CalibrationPublic, IsoDate, Page, SafeInt, SensorCreate, SensorPublic, SetupCreate, SetupPublic

router = APIRouter(tags=["sensors"])


@router.get("/sensors", response_model=Page[SensorPublic])
def list_sensors(scope: ScopeDep, db: DbDep, page: PageDep, team_id: SafeInt | None = None) -> Page[SensorPublic]:
    with db.read() as r:
        rows, total = svc.list_sensors(r, scope, page.limit, page.offset, team_id)
    return Page(items=[SensorPublic.of(s) for s in rows], total=total, limit=page.limit, offset=page.offset)


@router.post("/sensors", response_model=SensorPublic, status_code=status.HTTP_201_CREATED)
def create_sensor(body: SensorCreate, scope: ScopeDep, db: DbDep) -> SensorPublic:
    with db.write() as w:
        return SensorPublic.of(svc.create_sensor(w, scope, body.team_id, body.serial, body.model))


@router.get("/sensors/{sensor_id}", response_model=SensorPublic)
def get_sensor(sensor_id: SafeInt, scope: ScopeDep, db: DbDep) -> SensorPublic:
    with db.read() as r:
        return SensorPublic.of(svc.get_sensor(r, scope, sensor_id))


@router.post("/sensors/{sensor_id}/calibrations", response_model=CalibrationPublic,
             status_code=status.HTTP_201_CREATED)
def add_calibration(sensor_id: SafeInt, scope: ScopeDep, db: DbDep,
                    calibration: dict = Body(description="one IMU's calibration (the format `throwlab calibrate` "
                                                         "writes): gyroscope / accelerometer / magnetometer")
                    ) -> CalibrationPublic:
    """A new calibration; it becomes the sensor's current one."""
    with db.write() as w:
        return CalibrationPublic.of(svc.add_calibration(w, scope, sensor_id, calibration))


@router.get("/sensors/{sensor_id}/calibrations", response_model=Page[CalibrationPublic])
def list_calibrations(sensor_id: SafeInt, scope: ScopeDep, db: DbDep, page: PageDep) -> Page[CalibrationPublic]:
    """Newest first."""
    with db.read() as r:
        rows, total = svc.list_calibrations(r, scope, sensor_id, page.limit, page.offset)
    return Page(items=[CalibrationPublic.of(c) for c in rows], total=total, limit=page.limit, offset=page.offset)


@router.get("/setups", response_model=Page[SetupPublic])
def list_setups(scope: ScopeDep, db: DbDep, page: PageDep, athlete_id: SafeInt | None = None,
                date: IsoDate | None = None) -> Page[SetupPublic]:
    with db.read() as r:
        rows, total = svc.list_setups(r, scope, page.limit, page.offset, athlete_id, date)
    return Page(items=[SetupPublic.of(s) for s in rows], total=total, limit=page.limit, offset=page.offset)


@router.post("/setups", response_model=SetupPublic, status_code=status.HTTP_201_CREATED)
def create_setup(body: SetupCreate, scope: ScopeDep, db: DbDep) -> SetupPublic:
    """An athlete's sensor placement for one day; sessions of that day name it with ``setup_id``."""
    with db.write() as w:
        return SetupPublic.of(svc.create_setup(w, scope, body.athlete_id, body.date, body.upper_arm_sensor_id,
                                               body.forearm_sensor_id, body.placement))


@router.get("/setups/{setup_id}", response_model=SetupPublic)
def get_setup(setup_id: SafeInt, scope: ScopeDep, db: DbDep) -> SetupPublic:
    with db.read() as r:
        return SetupPublic.of(svc.get_setup(r, scope, setup_id))
