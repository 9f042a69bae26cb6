//! Corrections to a plan as undoable commands.
//!
//! Every edit is a list of [`Change`]s, each holding a block before and after (`None` for a
//! block that does not exist on that side). Applying an edit puts the `after` blocks in
//! place, undoing puts the `before` blocks back at the index they had. One representation
//! covers set type, set pose, delete, add and status changes, singly or in batches, and it
//! serialises, so the history is kept in the session file.
//!
//! Pure logic: no UI, no GPU.

use crate::plan::{Block, Plan, Status};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

/// One block changed by an edit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Change {
    /// The block id.
    pub id: u32,
    /// Index of the block in `plan.blocks` before the edit (where undo puts it back).
    pub index: usize,
    /// The block before the edit; `None` when the edit adds it.
    pub before: Option<Block>,
    /// The block after the edit; `None` when the edit deletes it.
    pub after: Option<Block>,
}

/// An undoable edit: a label for menus and the log, and what it changes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Edit {
    /// What the user did, e.g. "set type of block 3 to TP8".
    pub label: String,
    /// The blocks it changes.
    pub changes: Vec<Change>,
}

/// Why an edit could not be made. The plan is unchanged in every case.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EditError {
    /// No block has that id (it may have been deleted).
    #[error("no block with id {0}")]
    NoSuchBlock(u32),
    /// A block with that id exists already (adding).
    #[error("a block with id {0} exists already")]
    DuplicateId(u32),
    /// The type is not in the catalog.
    #[error("unknown block type {0:?}")]
    UnknownType(String),
    /// A coordinate or angle is NaN or infinite.
    #[error("{0} is not a finite number")]
    NotFinite(&'static str),
    /// The plan no longer matches what the edit expects (a bug or a corrupt history).
    #[error("the plan does not match the edit ({0})")]
    Mismatch(String),
}

fn find(plan: &Plan, id: u32) -> Result<(usize, &Block), EditError> {
    plan.blocks.iter().enumerate().find(|(_, b)| b.id == id).ok_or(EditError::NoSuchBlock(id))
}

/// The status a block gets when its type or pose is changed by hand.
fn edited(status: Status) -> Status {
    match status {
        Status::Added => Status::Added,
        Status::Supplemental => Status::Supplemental,
        _ => Status::Edited,
    }
}

impl Edit {
    fn single(label: String, index: usize, before: Option<Block>, after: Option<Block>) -> Edit {
        let id = before.as_ref().or(after.as_ref()).map_or(0, |b| b.id);
        Edit { label, changes: vec![Change { id, index, before, after }] }
    }

    fn modify(plan: &Plan, id: u32, label: String, f: impl FnOnce(&mut Block)) -> Result<Edit, EditError> {
        let (index, block) = find(plan, id)?;
        let mut after = block.clone();
        f(&mut after);
        Ok(Edit::single(label, index, Some(block.clone()), Some(after)))
    }

    /// Changes a block's type. `known_types` is the catalog's names (empty: no check). The fit
    /// figures are taken from the block's `scores` for the new type when it has one; otherwise
    /// they stay as they were until the block is refitted.
    pub fn set_type(plan: &Plan, id: u32, type_name: &str, known_types: &[String]) -> Result<Edit, EditError> {
        if !known_types.is_empty() && !known_types.iter().any(|t| t == type_name) {
            return Err(EditError::UnknownType(type_name.to_string()));
        }
        Edit::modify(plan, id, format!("set type of block {id} to {type_name}"), |b| {
            b.type_name = type_name.to_string();
            if let Some(&s) = b.scores.get(type_name) {
                b.fitness = s;
            }
            b.status = edited(b.status);
        })
    }

    /// Sets a block's pose: position (survey frame) and rotation (`world_from_block`).
    pub fn set_pose(plan: &Plan, id: u32, position: DVec3, rotation: DMat3) -> Result<Edit, EditError> {
        if !position.is_finite() {
            return Err(EditError::NotFinite("position"));
        }
        if !rotation.is_finite() {
            return Err(EditError::NotFinite("rotation"));
        }
        // Re-orthonormalise so that numeric entry or many small drags keep a proper rotation.
        let rotation = DMat3::from_quat(glam::DQuat::from_mat3(&rotation).normalize());
        Edit::modify(plan, id, format!("move block {id}"), |b| {
            b.position = position.to_array();
            b.set_rotation(rotation);
            b.status = edited(b.status);
        })
    }

    /// Moves a block by `delta` (survey frame, metres).
    pub fn translate(plan: &Plan, id: u32, delta: DVec3) -> Result<Edit, EditError> {
        let (_, b) = find(plan, id)?;
        let mut e = Edit::set_pose(plan, id, b.position_vec() + delta, b.rotation_matrix())?;
        e.label = format!("move block {id} by ({:.3}, {:.3}, {:.3}) m", delta.x, delta.y, delta.z);
        Ok(e)
    }

    /// Rotates a block by `degrees` about a world axis through its position.
    pub fn rotate(plan: &Plan, id: u32, axis: DVec3, degrees: f64) -> Result<Edit, EditError> {
        if !degrees.is_finite() {
            return Err(EditError::NotFinite("angle"));
        }
        let axis = axis.try_normalize().ok_or(EditError::NotFinite("axis"))?;
        let (_, b) = find(plan, id)?;
        let r = DMat3::from_axis_angle(axis, degrees.to_radians()) * b.rotation_matrix();
        let mut e = Edit::set_pose(plan, id, b.position_vec(), r)?;
        e.label = format!("rotate block {id} by {degrees:.1}°");
        Ok(e)
    }

    /// Puts a refitted pose in place: type, pose and fit figures (`position` in the survey
    /// frame), as one undo step.
    #[allow(clippy::too_many_arguments)]
    pub fn refit(plan: &Plan, id: u32, type_name: &str, position: DVec3, rotation: DMat3, fitness: f64, rmse: f64, points: u64, label: String) -> Result<Edit, EditError> {
        let mut e = Edit::set_pose(plan, id, position, rotation)?;
        e.label = label;
        if let Some(c) = e.changes.first_mut()
            && let Some(after) = c.after.as_mut()
        {
            after.type_name = type_name.to_string();
            after.fitness = fitness;
            after.rmse = rmse;
            after.points = points;
        }
        Ok(e)
    }

    /// Marks a block's review status.
    pub fn set_status(plan: &Plan, id: u32, status: Status) -> Result<Edit, EditError> {
        Edit::modify(plan, id, format!("mark block {id} {}", status.name()), |b| b.status = status)
    }

    /// Deletes a block (a false detection).
    pub fn delete(plan: &Plan, id: u32) -> Result<Edit, EditError> {
        let (index, block) = find(plan, id)?;
        Ok(Edit::single(format!("delete block {id}"), index, Some(block.clone()), None))
    }

    /// Adds a block (status `added`) at the end of the plan.
    pub fn add(plan: &Plan, mut block: Block) -> Result<Edit, EditError> {
        if plan.block(block.id).is_some() {
            return Err(EditError::DuplicateId(block.id));
        }
        if !block.position_vec().is_finite() {
            return Err(EditError::NotFinite("position"));
        }
        block.status = Status::Added;
        Ok(Edit::single(format!("add block {} ({})", block.id, block.type_name), plan.blocks.len(), None, Some(block)))
    }

    /// Replaces every block with `blocks` (a pipeline run's result) as one undo step; the new
    /// blocks keep their status.
    pub fn replace_all(plan: &Plan, blocks: Vec<Block>, label: impl Into<String>) -> Edit {
        let mut changes: Vec<Change> = plan
            .blocks
            .iter()
            .enumerate()
            .rev()
            .map(|(index, b)| Change { id: b.id, index, before: Some(b.clone()), after: None })
            .collect();
        changes.extend(blocks.into_iter().enumerate().map(|(index, b)| Change { id: b.id, index, before: None, after: Some(b) }));
        Edit { label: label.into(), changes }
    }

    /// Several edits as one undo step (e.g. "mark all confirmed").
    pub fn batch(label: impl Into<String>, edits: Vec<Edit>) -> Edit {
        Edit { label: label.into(), changes: edits.into_iter().flat_map(|e| e.changes).collect() }
    }

    /// The id of the first block the edit touches.
    pub fn first_id(&self) -> Option<u32> {
        self.changes.first().map(|c| c.id)
    }
}

/// A fresh id for a new block: one more than the largest in use.
pub fn next_id(plan: &Plan) -> u32 {
    plan.blocks.iter().map(|b| b.id).max().map_or(1, |m| m.saturating_add(1))
}

/// Puts `to` in place of `from` for every change, in order (`forward`) or in reverse.
/// Checks every change first, so a failed apply leaves the plan as it was.
fn apply_changes(plan: &mut Plan, edit: &Edit, forward: bool) -> Result<(), EditError> {
    let steps: Vec<(&Change, &Option<Block>, &Option<Block>)> = if forward {
        edit.changes.iter().map(|c| (c, &c.before, &c.after)).collect()
    } else {
        edit.changes.iter().rev().map(|c| (c, &c.after, &c.before)).collect()
    };
    let mut work = plan.blocks.clone();
    for (c, from, to) in steps {
        let at = work.iter().position(|b| b.id == c.id);
        match (from, to, at) {
            (Some(f), Some(t), Some(i)) => {
                if work.get(i) != Some(f) {
                    return Err(EditError::Mismatch(format!("block {} differs from the edit's record", c.id)));
                }
                work[i] = t.clone();
            }
            (Some(_), None, Some(i)) => {
                work.remove(i);
            }
            (None, Some(t), None) => {
                let index = c.index.min(work.len());
                work.insert(index, t.clone());
            }
            (None, Some(_), Some(_)) => return Err(EditError::DuplicateId(c.id)),
            (Some(_), _, None) => return Err(EditError::NoSuchBlock(c.id)),
            (None, None, _) => {}
        }
    }
    plan.blocks = work;
    Ok(())
}

/// Undo and redo stacks. New edits clear the redo stack.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct History {
    /// Edits done, oldest first.
    pub undo: Vec<Edit>,
    /// Edits undone, most recently undone last.
    pub redo: Vec<Edit>,
}

impl History {
    /// Applies an edit to the plan and records it. On error nothing changes.
    pub fn apply(&mut self, plan: &mut Plan, edit: Edit) -> Result<(), EditError> {
        apply_changes(plan, &edit, true)?;
        self.undo.push(edit);
        self.redo.clear();
        Ok(())
    }

    /// Undoes the last edit; `Ok(None)` when there is nothing to undo.
    pub fn undo(&mut self, plan: &mut Plan) -> Result<Option<&Edit>, EditError> {
        let Some(edit) = self.undo.pop() else { return Ok(None) };
        if let Err(e) = apply_changes(plan, &edit, false) {
            self.undo.push(edit);
            return Err(e);
        }
        self.redo.push(edit);
        Ok(self.redo.last())
    }

    /// Redoes the last undone edit; `Ok(None)` when there is nothing to redo.
    pub fn redo(&mut self, plan: &mut Plan) -> Result<Option<&Edit>, EditError> {
        let Some(edit) = self.redo.pop() else { return Ok(None) };
        if let Err(e) = apply_changes(plan, &edit, true) {
            self.redo.push(edit);
            return Err(e);
        }
        self.undo.push(edit);
        Ok(self.undo.last())
    }

    /// Label of the edit that undo would revert.
    pub fn undo_label(&self) -> Option<&str> {
        self.undo.last().map(|e| e.label.as_str())
    }

    /// Label of the edit that redo would repeat.
    pub fn redo_label(&self) -> Option<&str> {
        self.redo.last().map(|e| e.label.as_str())
    }

    /// Forgets everything (a new plan was opened).
    pub fn clear(&mut self) {
        self.undo.clear();
        self.redo.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan3() -> Plan {
        let mut p = Plan::new(DVec3::new(1000.0, 2000.0, 0.0), "c.toml");
        for id in 1..=3 {
            p.blocks.push(Block::new(id, "TP4", DVec3::new(1000.0 + id as f64, 2000.0, 1.0), DMat3::IDENTITY));
        }
        p
    }

    fn types() -> Vec<String> {
        vec!["TP4".into(), "TP8".into()]
    }

    #[test]
    fn set_type_undo_redo_round_trips() {
        let mut plan = plan3();
        let original = plan.clone();
        let mut h = History::default();
        let e = Edit::set_type(&plan, 2, "TP8", &types()).unwrap();
        h.apply(&mut plan, e).unwrap();
        assert_eq!(plan.block(2).unwrap().type_name, "TP8");
        assert_eq!(plan.block(2).unwrap().status, Status::Edited);
        h.undo(&mut plan).unwrap();
        assert_eq!(plan, original);
        h.redo(&mut plan).unwrap();
        assert_eq!(plan.block(2).unwrap().type_name, "TP8");
        assert!(h.redo.is_empty());
    }

    #[test]
    fn unknown_type_and_missing_block_are_errors() {
        let plan = plan3();
        assert_eq!(Edit::set_type(&plan, 2, "XX", &types()), Err(EditError::UnknownType("XX".into())));
        assert_eq!(Edit::delete(&plan, 9), Err(EditError::NoSuchBlock(9)));
        assert_eq!(Edit::translate(&plan, 1, DVec3::new(f64::NAN, 0.0, 0.0)), Err(EditError::NotFinite("position")));
    }

    #[test]
    fn delete_undo_restores_order() {
        let mut plan = plan3();
        let original = plan.clone();
        let mut h = History::default();
        let e = Edit::delete(&plan, 2).unwrap();
        h.apply(&mut plan, e).unwrap();
        assert_eq!(plan.blocks.iter().map(|b| b.id).collect::<Vec<_>>(), vec![1, 3]);
        h.undo(&mut plan).unwrap();
        assert_eq!(plan, original);
    }

    #[test]
    fn add_gets_added_status_and_new_id() {
        let mut plan = plan3();
        let mut h = History::default();
        let id = next_id(&plan);
        assert_eq!(id, 4);
        let b = Block::new(id, "TP8", DVec3::new(1005.0, 2001.0, 0.5), DMat3::IDENTITY);
        let e = Edit::add(&plan, b.clone()).unwrap();
        h.apply(&mut plan, e).unwrap();
        assert_eq!(plan.block(4).unwrap().status, Status::Added);
        assert_eq!(Edit::add(&plan, b), Err(EditError::DuplicateId(4)));
        h.undo(&mut plan).unwrap();
        assert!(plan.block(4).is_none());
    }

    #[test]
    fn move_and_rotate_keep_a_proper_rotation_and_exact_position() {
        let mut plan = plan3();
        let mut h = History::default();
        let e = Edit::translate(&plan, 1, DVec3::new(0.25, -0.5, 0.001)).unwrap();
        h.apply(&mut plan, e).unwrap();
        let p = plan.block(1).unwrap().position;
        assert_eq!(p, [1001.25, 1999.5, 1.001]);
        for _ in 0..36 {
            let e = Edit::rotate(&plan, 1, DVec3::Z, 10.0).unwrap();
        h.apply(&mut plan, e).unwrap();
        }
        plan.validate().unwrap();
        let r = plan.block(1).unwrap().rotation_matrix();
        assert!((r - DMat3::IDENTITY).to_cols_array().iter().all(|v| v.abs() < 1e-9));
        for _ in 0..37 {
            h.undo(&mut plan).unwrap();
        }
        assert_eq!(plan, plan3());
    }

    #[test]
    fn new_edit_clears_redo_and_batch_undoes_at_once() {
        let mut plan = plan3();
        let mut h = History::default();
        let e = Edit::delete(&plan, 1).unwrap();
        h.apply(&mut plan, e).unwrap();
        h.undo(&mut plan).unwrap();
        assert_eq!(h.redo.len(), 1);
        let batch = Edit::batch(
            "confirm all",
            plan.blocks.iter().map(|b| Edit::set_status(&plan, b.id, Status::Confirmed).unwrap()).collect(),
        );
        h.apply(&mut plan, batch).unwrap();
        assert!(h.redo.is_empty());
        assert!(plan.blocks.iter().all(|b| b.status == Status::Confirmed));
        h.undo(&mut plan).unwrap();
        assert_eq!(plan, plan3());
    }

    #[test]
    fn undo_on_a_changed_plan_fails_and_changes_nothing() {
        let mut plan = plan3();
        let mut h = History::default();
        let e = Edit::set_type(&plan, 1, "TP8", &types()).unwrap();
        h.apply(&mut plan, e).unwrap();
        plan.blocks[0].type_name = "TP2".into(); // changed behind the history's back
        let before = plan.clone();
        assert!(matches!(h.undo(&mut plan), Err(EditError::Mismatch(_))));
        assert_eq!(plan, before);
        assert_eq!(h.undo.len(), 1);
    }

    #[test]
    fn replace_all_is_one_undoable_step() {
        let mut plan = plan3();
        let mut h = History::default();
        let new = vec![Block::new(1, "TP8", DVec3::new(1.0, 2.0, 3.0), DMat3::IDENTITY), Block::new(9, "TP4", DVec3::ONE, DMat3::IDENTITY)];
        let e = Edit::replace_all(&plan, new.clone(), "run");
        h.apply(&mut plan, e).unwrap();
        assert_eq!(plan.blocks, new);
        h.undo(&mut plan).unwrap();
        assert_eq!(plan, plan3());
    }

    #[test]
    fn history_serialises() {
        let mut plan = plan3();
        let mut h = History::default();
        let e = Edit::delete(&plan, 3).unwrap();
        h.apply(&mut plan, e).unwrap();
        let text = serde_json::to_string(&h).unwrap();
        let back: History = serde_json::from_str(&text).unwrap();
        assert_eq!(back, h);
    }
}
