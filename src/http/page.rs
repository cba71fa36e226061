//! The one paging shape of every list (`GET /v1/motions`, `/v1/tasks`,
//! `/v1/templates`, `/v1/skeletons`): the query parameters `offset` and
//! `limit` ([`PageParams`]), and an answer object `{results, offset, limit,
//! total}` declared once (`page_type!`) and named per item type
//! ([`MotionPage`], [`TaskPage`], [`TemplatePage`], [`SkeletonPage`]), so
//! that generated SDKs get one named model per list with the same fields
//! (the motions' page has two more: the summed duration and the labels).

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::error::{check_limit, ApiResult};
use super::skeletons::SkeletonView;
use super::wire::{Motion, Task, Template};
use crate::engine::Listing;

/// The page size when `limit` is not given.
pub const DEFAULT_LIMIT: usize = 50;

/// The largest page (`limit`).
pub const MAX_LIMIT: usize = 1000;

/// Paging of a list.
#[derive(Debug, Clone, Copy, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageParams {
    /// Skip this many items, 0 to 4294967295 (default 0).
    #[serde(default)]
    #[param(maximum = 4_294_967_295_u64)]
    offset: u64,
    /// Page size: 1 to 1000 (default 50); 0 or more than 1000 is 422
    /// `invalid_field`.
    #[param(minimum = 1, maximum = 1000)]
    limit: Option<usize>,
}

/// A checked [`PageParams`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Paging {
    /// Items skipped.
    pub offset: usize,
    /// Page size, `1..=MAX_LIMIT`.
    pub limit: usize,
}

impl PageParams {
    /// The paging asked for, or 422 `invalid_field` for a `limit` outside
    /// `1..=1000`.
    pub fn checked(self) -> ApiResult<Paging> {
        let offset = u32::try_from(self.offset).map_err(|_| {
            super::error::invalid_field(format!(
                "offset {} is beyond 4294967295, the largest offset",
                self.offset
            ))
        })? as usize;
        Ok(Paging {
            offset,
            limit: check_limit(self.limit, DEFAULT_LIMIT, MAX_LIMIT)?,
        })
    }
}

/// Declares a page type: the items of one page of a list, with the offset
/// and limit asked for and the number of matching items in all; after a
/// `;`, fields of its own (such a page is built by its handler, the others
/// by `new`).
macro_rules! page_type {
    ($(#[$doc:meta])* $page:ident of $item:ty, $results:literal) => {
        page_type!(@struct $(#[$doc])* $page of $item, $results;);

        impl $page {
            /// The page of `listing` asked for with `paging`, its items
            /// converted to the wire type.
            pub fn new<T: Into<$item>>(listing: Listing<T>, paging: Paging) -> $page {
                $page {
                    results: listing.items.into_iter().map(Into::into).collect(),
                    offset: paging.offset,
                    limit: paging.limit,
                    total: listing.total,
                }
            }
        }
    };
    ($(#[$doc:meta])* $page:ident of $item:ty, $results:literal; $($extra:tt)+) => {
        page_type!(@struct $(#[$doc])* $page of $item, $results; $($extra)+);
    };
    (@struct $(#[$doc:meta])* $page:ident of $item:ty, $results:literal; $($extra:tt)*) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Serialize, ToSchema)]
        pub struct $page {
            #[doc = $results]
            pub results: Vec<$item>,
            /// Offset of the first result (as asked for).
            pub offset: usize,
            /// Page size asked for (the last page may hold fewer).
            #[schema(minimum = 1, maximum = 1000)]
            pub limit: usize,
            /// Matching items in all; the next page starts at `offset + limit`
            /// while that is less than `total`.
            pub total: usize,
            $($extra)*
        }
    };
}

page_type!(
    /// A page of motions, with the summed duration of all that match and
    /// the labels of the catalogue.
    MotionPage of Motion,
    "The motions of this page, in the order asked for (`sort`, `order`; id order by default).";
    /// Summed duration in seconds of every matching motion (all pages).
    pub total_duration_s: f64,
    /// Every label of the catalogue, whatever the filter, with its number
    /// of motions, by label.
    pub labels: Vec<LabelCount>,
);

/// A label and how many motions carry it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct LabelCount {
    /// The label.
    pub label: String,
    /// Motions with this label.
    pub n_motions: usize,
}

page_type!(
    /// A page of upload tasks.
    TaskPage of Task,
    "The tasks of this page, newest first."
);

page_type!(
    /// A page of motion templates.
    TemplatePage of Template,
    "The templates of this page, by name, then id."
);

page_type!(
    /// A page of stored skeletons.
    SkeletonPage of SkeletonView,
    "The skeletons of this page, by name, then id."
);
