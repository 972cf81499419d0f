//! A frame's checks (session, signature, retries) and the commands' execution on the
//! supervisor.

use super::*;

impl<const E: usize> Session<E> {
    pub(super) fn handle<Sup: Station>(
        &mut self,
        frame: Result<Frame<'_>, FrameError>,
        sup: &mut Sup,
        g: &GraphView<'_>,
        tx: &mut impl Tx,
        clock: &mut dyn FnMut() -> u32,
    ) {
        let t0 = clock();
        let frame = match frame {
            Ok(f) => f,
            Err(e) => return self.refuse(None, e.into(), tx),
        };
        let signed = match (&self.key, &frame.signature) {
            (None, None) => Ok(()),
            (None, Some(_)) => Err(SignError::NoKey),
            (Some(_), None) => Err(SignError::Unsigned),
            (Some(k), Some(sig)) => verify(k, frame.body, sig, &mut self.replay),
        };
        let checked = clock().wrapping_sub(t0);
        let payload = frame.payload;
        if let Err(e) = signed {
            return self.refuse(request_id_of(payload), e.into(), tx);
        }
        if self.key.is_some() && !self.boot_known {
            return self.refuse(request_id_of(payload), LinkError::NoBootId, tx);
        }
        let Some(hf) = from_payload::<HostFrame>(payload) else {
            return self.refuse(request_id_of(payload), LinkError::BadMessage, tx);
        };
        let req_id = hf.req_id;
        let cmd_crc = CRC32.checksum(after_seq(payload).unwrap_or(payload));
        if let Command::Hello = hf.cmd {
            // Always executed (it only opens a session), never answered from the cache: a
            // new host may reuse request ids of the previous one.
            self.open = true;
            self.attested = false;
            self.cache.clear();
            self.last_req = None;
        } else if !self.open {
            return self.refuse(Some(req_id), LinkError::NoSession, tx);
        } else if let Some(c) = self.cache.iter().find(|c| c.req_id == req_id) {
            if c.cmd_crc != cmd_crc {
                return self.refuse(Some(req_id), LinkError::RequestIdReused, tx);
            }
            let msg = c.msg.clone();
            self.stats.frames_ok = self.stats.frames_ok.wrapping_add(1);
            self.stats.retries = self.stats.retries.wrapping_add(1);
            return self.send(&msg, tx);
        } else if self.last_req.is_some_and(|last| req_id <= last) {
            return self.refuse(Some(req_id), LinkError::StaleRequest, tx);
        } else if self.key.is_some() && !self.attested {
            // A signed session proves it is this boot's before anything else: the device
            // forgot the timestamps it had seen when it restarted, so frames recorded before
            // would pass the replay check.
            match hf.cmd {
                Command::Attest { boot } if boot == self.boot => self.attested = true,
                _ => return self.refuse(Some(req_id), LinkError::Unattested, tx),
            }
        }
        self.stats.frames_ok = self.stats.frames_ok.wrapping_add(1);
        let measured = !matches!(hf.cmd, Command::Cost);
        let t1 = clock();
        let reply = self.execute(hf.cmd, sup, g);
        let t2 = clock();
        let mut events = Vec::new();
        while events.len() < MAX_EVENTS {
            let Some(e) = self.events.q.pop_front() else {
                break;
            };
            // Cannot fail: the loop stops at capacity.
            let _ = events.push(wire_event(e));
        }
        let msg = DeviceMsg::Reply {
            req_id,
            reply,
            events,
            pending: self.events.q.len() as u16,
            boot: self.boot,
        };
        // Into a vector, not a zeroed buffer of the largest payload (about 1 000
        // instructions a frame); borrowed by the encoder, never moved (a move copies it whole).
        let mut payload: Vec<u8, MAX_PAYLOAD> = Vec::new();
        if to_payload_vec(&msg, &mut payload).is_err() {
            return self.refuse(Some(req_id), LinkError::Capacity, tx);
        }
        self.last_req = Some(req_id);
        let signing = self.send_timed(&payload, tx, clock);
        if self.cache.is_full() {
            self.cache.pop_front();
        }
        // Cannot fail: one slot was just made.
        let _ = self.cache.push_back(Cached {
            req_id,
            cmd_crc,
            msg: payload,
        });
        if measured {
            let (check, sign) = if self.key.is_some() {
                (checked, signing)
            } else {
                (0, 0)
            };
            self.cost = Cost {
                execute: t2.wrapping_sub(t1),
                frame: clock().wrapping_sub(t0),
                check,
                sign,
            };
        }
    }

    pub(super) fn refuse(&mut self, req_id: Option<u32>, error: LinkError, tx: &mut impl Tx) {
        self.stats.frames_bad = self.stats.frames_bad.wrapping_add(1);
        // Encoded as replies are (one serialiser of `DeviceMsg` in the binary, not two).
        let mut buf: Vec<u8, MAX_PAYLOAD> = Vec::new();
        if to_payload_vec(&DeviceMsg::Error { req_id, error }, &mut buf).is_ok() {
            self.send(&buf, tx);
        }
    }

    /// Sends a message after a fresh sequence number.
    pub(super) fn send(&mut self, msg: &[u8], tx: &mut impl Tx) {
        self.send_timed(msg, tx, &mut || 0);
    }

    /// [`Session::send`]; returns what signing it took by `clock`. Not inlined: one copy
    /// of the framing and signing for every caller (the signing's flash, measured).
    #[inline(never)]
    pub(super) fn send_timed(
        &mut self,
        msg: &[u8],
        tx: &mut impl Tx,
        clock: &mut dyn FnMut() -> u32,
    ) -> u32 {
        let mut head = [0u8; 5];
        let Ok(n) = to_payload(&self.seq, &mut head) else {
            return 0;
        };
        self.seq = self.seq.wrapping_add(1);
        let parts = [head.get(..n).unwrap_or(&[]), msg];
        // Only the bytes this frame can take are zeroed, not a whole largest frame.
        let mut out: Vec<u8, MAX_FRAME> = Vec::new();
        let len = parts.iter().map(|p| p.len()).sum();
        let need = frame_len_max(len, self.key.is_some()).min(MAX_FRAME);
        if out.resize(need, 0).is_err() {
            self.stats.tx_dropped = self.stats.tx_dropped.wrapping_add(1);
            return 0;
        }
        // A reply's timestamp is newer than its last and than any the host sent (the
        // device has no clock of its own: MAVLink's rule for such a system).
        let t = clock();
        let sig = self.key.as_ref().map(|k| {
            self.sent_ts = (self.sent_ts + 1).max(self.replay.newest() + 1);
            signature(k, &parts, DEVICE_LINK, self.sent_ts)
        });
        let signing = clock().wrapping_sub(t);
        let sent = frame_parts_with(&parts, sig.as_ref(), &mut out)
            .ok()
            .and_then(|len| out.get(..len))
            .map(|frame| tx.send(frame));
        if sent != Some(Ok(())) {
            self.stats.tx_dropped = self.stats.tx_dropped.wrapping_add(1);
        }
        signing
    }

    /// A restore step ([`Command::Restore`]).
    pub(super) fn restore<Sup: Station>(
        &mut self,
        step: Restore,
        sup: &mut Sup,
        g: &GraphView<'_>,
    ) -> Reply {
        let r = match step {
            Restore::Begin { k } => {
                // A restore that started over (the host restarted during it) begins afresh:
                // everything it put back came from the host, and nothing else happened.
                if self.restoring && sup.attach(g).is_err() {
                    return Reply::Refused(Refusal::Internal);
                }
                sup.restore_clock(Step(k)).map(|()| self.restoring = true)
            }
            _ if !self.restoring => {
                return Reply::Refused(Refusal::Restore(RestoreError::NotRestoring))
            }
            Restore::Flight(f) => {
                let st = Standing {
                    t_alloc: Step(f.t_alloc),
                    t_max: f.t_max,
                    t_check: Step(f.t_check),
                    completed: f.completed,
                    released: f.released,
                    reported_m: f.reported_m,
                    done: f.done,
                    overdue: f.overdue,
                    conformance: match f.conformance {
                        WireConformance::Conforming => Conformance::Conforming,
                        WireConformance::Nonconforming => Conformance::Nonconforming,
                        WireConformance::Contingent => Conformance::Contingent,
                    },
                    conflict: f.conflict,
                };
                let req = request_of(&f.request);
                sup.restore_flight(g, usize::from(f.slot), req, (&f.path, f.len), st)
            }
            Restore::Path { uas, segments } => sup.restore_path(g, uas, &segments),
            Restore::Windows { uas, windows } => sup.restore_windows(
                uas,
                windows
                    .iter()
                    .map(|w| (u32::from(w.after), u32::from(w.ticks))),
            ),
            Restore::Waiting(r) => sup.restore_waiting(request_of(&r)),
            Restore::End if !sup.restore_complete() => {
                Err(crate::supervisor::RestoreError::Incomplete)
            }
            Restore::End => {
                self.restoring = false;
                Ok(())
            }
        };
        match r {
            Ok(()) => Reply::Ack,
            Err(e) => Reply::Refused(Refusal::Restore(restore_error(e))),
        }
    }

    pub(super) fn execute<Sup: Station>(
        &mut self,
        cmd: Command,
        sup: &mut Sup,
        g: &GraphView<'_>,
    ) -> Reply {
        let ack = |r: Result<(), CommandError>| match r {
            Ok(()) => Reply::Ack,
            Err(e) => Reply::Refused(refusal(e)),
        };
        // While restoring, only closures change state (they are part of the restore).
        if self.restoring && cmd.changes_state() && !matches!(cmd, Command::Close(_)) {
            return Reply::Refused(Refusal::Restore(RestoreError::Restoring));
        }
        let out = &mut self.events;
        match cmd {
            Command::Restore(step) => self.restore(step, sup, g),
            Command::Attest { .. } => Reply::Ack,
            Command::Hello => Reply::Hello(HelloInfo {
                protocol: PROTOCOL_VERSION,
                firmware: FIRMWARE_VERSION,
                graph_format: FORMAT_VERSION,
                graph_crc: g.header().crc,
                city_hash: g.header().city_hash,
                segments: g.segment_count(),
                n_t: sup.config().n_t,
                alpha: sup.config().alpha,
                max_wait: sup.config().no_path.max_wait(),
                capacity: Capacity {
                    segments: Sup::SEGMENTS as u32,
                    flights: Sup::FLIGHTS as u16,
                    path: Sup::PATH.min(MAX_PATH) as u16,
                    queue: Sup::QUEUE as u16,
                    events: E as u16,
                },
                time: time_info(sup.config()),
                boot: self.boot,
                fresh: sup.is_fresh() && !self.restoring,
            }),
            Command::Submit {
                uas,
                start,
                goal,
                submitted,
                speed_cm_s,
                fixed_wing,
            } => {
                let (Some(start), Some(goal)) = (start.segment(g), goal.segment(g)) else {
                    return Reply::Rejected(RejectReason::NoSuchSegment);
                };
                let req = request_of(&RestoredRequest {
                    uas,
                    start,
                    goal,
                    submitted,
                    speed_cm_s,
                    fixed_wing,
                });
                match sup.submit(g, req) {
                    Ok(RequestReply::Allocated { t_max, t_check, .. }) => Reply::Allocated {
                        path: sup
                            .flight(uas)
                            .map(|f| wire_path(sup.path(f)))
                            .unwrap_or_default(),
                        t_max,
                        t_check: t_check.get(),
                        windows: wire_windows(sup, uas),
                    },
                    Ok(RequestReply::Queued) => Reply::Queued,
                    Ok(RequestReply::Rejected(r)) => Reply::Rejected(reject_reason(r)),
                    Err(e) => Reply::Refused(refusal(e)),
                }
            }
            Command::Progress { uas, completed } => ack(sup.progress(uas, completed)),
            Command::ProgressAt { uas, segment } => ack(sup.progress_at(uas, segment)),
            Command::Arrived { uas } => ack(sup.arrived(uas)),
            Command::Cancel { uas } => ack(sup.cancel(uas)),
            Command::Close(Area::Segments(ids)) => area(sup.close(&ids, out)),
            Command::Reopen(Area::Segments(ids)) => area(sup.reopen(&ids, out)),
            Command::Close(Area::Box { min, max }) => area(sup.close_box(g, min, max, out)),
            Command::Reopen(Area::Box { min, max }) => area(sup.reopen_box(g, min, max, out)),
            Command::Tick { k } => match sup.step(g, Step(k), out) {
                Ok(r) => Reply::Stepped {
                    released: r.released,
                    segments_released: r.segments_released,
                    served: r.served,
                },
                Err(e) => Reply::Refused(refusal(e)),
            },
            Command::Status => {
                let (reserved, closed) = sup.occupancy();
                Reply::Status(StatusInfo {
                    k: sup.now().get(),
                    flights: sup.flights().count() as u16,
                    waiting: sup.waiting().count() as u16,
                    reserved,
                    closed,
                    lost_events: self.events.lost,
                    frames_ok: self.stats.frames_ok,
                    frames_bad: self.stats.frames_bad,
                    stack_peak: self.stack_probe.map_or(0, |f| f()),
                })
            }
            Command::GetFlight { uas } => {
                if let Some(f) = sup.flight(uas) {
                    let slot = sup.slot_of_uas(uas).map_or(u16::MAX, |s| s as u16);
                    Reply::Flight(flight_info(f, sup.path(f), sup.now(), slot))
                } else if let Some(r) = sup.waiting().find(|r| r.uas == uas) {
                    Reply::Flight(FlightInfo {
                        uas,
                        state: FlightState::Waiting,
                        start: r.start,
                        goal: r.goal,
                        submitted: r.submitted.get(),
                        t_alloc: 0,
                        t_max: 0,
                        t_check: 0,
                        completed: 0,
                        released: 0,
                        path: Vec::new(),
                        speed_cm_s: r.speed_cm_s,
                        reported_m: 0.0,
                        conformance: WireConformance::Conforming,
                        slot: u16::MAX,
                        fixed_wing: !r.airframe.hovers(),
                        overdue: false,
                        conflict: false,
                    })
                } else {
                    Reply::Refused(Refusal::UnknownFlight)
                }
            }
            Command::Poll => Reply::Ack,
            Command::Cost => Reply::Cost {
                execute: self.cost.execute,
                frame: self.cost.frame,
                check: self.cost.check,
                sign: self.cost.sign,
            },
            Command::Version => Reply::Version(VersionInfo {
                protocol: PROTOCOL_VERSION,
                firmware: FIRMWARE_VERSION,
                graph_format: FORMAT_VERSION,
            }),
            Command::ProgressM { uas, metres } => ack(sup.progress_m(g, uas, metres)),
            Command::Schedule { uas } => match sup.flight(uas) {
                Some(f) => Reply::Schedule(schedule(g, f, sup)),
                None => Reply::Refused(Refusal::UnknownFlight),
            },
        }
    }
}
