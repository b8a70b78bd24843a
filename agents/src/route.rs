//! The route a robot drives toward its goal: the patrol-graph vertices of a shortest path (by the
//! strategy's costs, or the baselines' routing memory), each leg planned on the static
//! occupancy map, laid out as the navigator's waypoints.
//!
//! The buffers are kept between routes; only an arc driven for the first time plans and caches
//! its polyline.

use std::collections::BTreeMap;

use allocation::graph::CsrGraph;
use allocation::{GoalUpdate, Outbox};
use glam::DVec2;

use crate::brain::Brain;
use crate::nav::Navigator;

/// What a goal update did to the route.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Applied {
    /// Nothing changed.
    Unchanged,
    /// The strategy dropped its goal: no route.
    Stopped,
    /// A new route to a new goal.
    NewRoute,
    /// The goal given up while the robot waited out an interference came back: the route
    /// driven before goes on.
    Resumed,
}

/// The route the navigator follows toward the goal, and the buffers that build it.
pub struct Route {
    /// The goal vertex being driven to.
    pub goal: Option<u32>,
    /// The goal the strategy dropped while the robot stood still for an interference; its
    /// route is kept in case the strategy takes the goal up again when the pause ends.
    suspended: Option<u32>,
    /// For each navigator waypoint, the patrol-graph vertex it is (None for intermediate points).
    vertex_of: Vec<Option<u32>>,
    /// After a blocked arc the next route starts back at the last vertex reached, not at the
    /// nearest one (which may lie behind the obstacle).
    pub came_back_from_block: bool,
    /// Planned polylines of the arcs driven so far, by (from, to) vertex.
    arc_paths: BTreeMap<(u32, u32), Vec<DVec2>>,
    hops: Vec<u32>,
    points: Vec<DVec2>,
    /// A scratch polyline (the first leg, a way back).
    pub leg: Vec<DVec2>,
}

impl Default for Route {
    fn default() -> Self {
        Route {
            goal: None,
            suspended: None,
            vertex_of: Vec::with_capacity(256),
            came_back_from_block: false,
            arc_paths: BTreeMap::new(),
            hops: Vec::with_capacity(64),
            points: Vec::with_capacity(256),
            leg: Vec::with_capacity(64),
        }
    }
}

impl Route {
    /// The patrol-graph vertex waypoint `waypoint` is, if it is one.
    pub fn vertex_at(&self, waypoint: usize) -> Option<u32> {
        self.vertex_of.get(waypoint).copied().flatten()
    }

    /// The first patrol-graph vertex at or after `waypoint`, with its waypoint index.
    pub fn next_vertex_from(&self, waypoint: usize) -> Option<(usize, u32)> {
        let rest = self.vertex_of.get(waypoint..)?;
        rest.iter().enumerate().find_map(|(k, v)| v.map(|v| (waypoint + k, v)))
    }

    /// Turn a strategy's goal decision into a route for the navigator. `start_hint` is the vertex
    /// to start from instead of the one nearest to the robot (after a blocked arc: the last
    /// vertex reached). `pausing`: the robot stands still for an interference, so a dropped goal
    /// keeps its route (the reference robot cancels its goal and sends it again after the wait:
    /// its navigation then plans from where it stands, which here is the route it was on).
    pub fn apply(
        &mut self,
        out: &mut Outbox,
        b: &mut Brain,
        nav: &mut Navigator,
        position: DVec2,
        start_hint: Option<u32>,
        pausing: bool,
    ) -> Applied {
        let goal = match std::mem::take(&mut out.goal) {
            GoalUpdate::Unchanged => return Applied::Unchanged,
            GoalUpdate::Stop if pausing && self.goal.is_some() => {
                self.suspended = self.goal.take();
                return Applied::Stopped;
            }
            GoalUpdate::Stop => {
                let had = self.goal.is_some() || self.suspended.is_some();
                self.drop_route(nav);
                return if had { Applied::Stopped } else { Applied::Unchanged };
            }
            GoalUpdate::Go(g) => g,
        };
        if self.suspended.take() == Some(goal) && !nav.is_idle() {
            self.goal = Some(goal);
            return Applied::Resumed;
        }
        if self.goal == Some(goal) && !nav.is_idle() {
            return Applied::Unchanged;
        }
        // The vertex sequence, from the vertex nearest to the robot (it may be between two).
        let nearest = b.graph.nearest_vertex([position.x, position.y]).unwrap_or(b.strategy.position());
        let from = start_hint.unwrap_or(nearest);
        self.hops.clear();
        self.hops.push(from);
        let mut v = from;
        while v != goal && self.hops.len() <= b.graph.vertex_count() {
            let hop = match &b.router {
                Some(r) => r.next_hop(v, goal),
                None => b.strategy.path_next_hop(v, goal),
            };
            match hop {
                Some(n) => {
                    self.hops.push(n);
                    v = n;
                }
                None => break,
            }
        }
        self.lay(b, position);
        self.goal = Some(goal);
        nav.set_route(self.points.iter().copied());
        Applied::NewRoute
    }

    /// No goal, no route.
    pub fn drop_route(&mut self, nav: &mut Navigator) {
        self.goal = None;
        self.suspended = None;
        self.vertex_of.clear();
        nav.set_route(std::iter::empty());
    }

    /// A goal dropped during an interference pause that was not taken up again when the pause
    /// ended: its route goes too.
    pub fn end_pause(&mut self, nav: &mut Navigator) {
        if self.suspended.is_some() && self.goal.is_none() {
            self.drop_route(nav);
        }
    }

    /// Plan the rest of the route again from where the robot is (the vertices from waypoint
    /// `waypoint` on, the way to the first of them planned afresh). `fresh` gives the navigator
    /// a new recovery allowance (else no progress on the new way is reported as a block).
    /// False when no vertex is left ahead.
    pub fn replan(
        &mut self,
        b: &mut Brain,
        nav: &mut Navigator,
        position: DVec2,
        waypoint: usize,
        fresh: bool,
    ) -> bool {
        self.hops.clear();
        self.hops.extend(self.vertex_of.get(waypoint..).unwrap_or(&[]).iter().flatten());
        if self.hops.is_empty() {
            return false;
        }
        self.lay(b, position);
        if fresh {
            nav.set_route(self.points.iter().copied());
        } else {
            nav.replan_route(self.points.iter().copied());
        }
        true
    }

    /// Lay `hops` out as waypoints: a leg planned from `position` to the first vertex, then each
    /// arc's (cached) polyline.
    fn lay(&mut self, b: &mut Brain, position: DVec2) {
        self.points.clear();
        self.vertex_of.clear();
        let from = self.hops[0];
        let first = vertex_pos(&b.graph, from);
        if b.planner.plan(position, first, &mut self.leg) {
            for &p in &self.leg[..self.leg.len() - 1] {
                self.points.push(p);
                self.vertex_of.push(None);
            }
        }
        self.points.push(first);
        self.vertex_of.push(Some(from));
        for i in 1..self.hops.len() {
            let (u, w) = (self.hops[i - 1], self.hops[i]);
            let (pu, pw) = (vertex_pos(&b.graph, u), vertex_pos(&b.graph, w));
            let planner = &mut b.planner;
            let path = self.arc_paths.entry((u, w)).or_insert_with(|| {
                let mut p = Vec::new();
                if !planner.plan(pu, pw, &mut p) {
                    p = vec![pw]; // no way on the static map: drive straight, the sensor decides
                }
                p
            });
            for &p in &path[..path.len() - 1] {
                self.points.push(p);
                self.vertex_of.push(None);
            }
            self.points.push(pw);
            self.vertex_of.push(Some(w));
        }
    }
}

/// A vertex's position as a vector.
pub fn vertex_pos(g: &CsrGraph, v: u32) -> DVec2 {
    let p = g.position(v);
    DVec2::new(p[0], p[1])
}
